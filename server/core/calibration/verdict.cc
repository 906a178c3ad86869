#include "server/core/calibration/verdict.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/core/calibration/calibration.h"

namespace uwb::calibration {
namespace {

// Findings of one check, worst first: (badness, level, text).
struct Finding {
  double score;
  VerdictLevel level;
  std::string text;
};

void Report(std::vector<Finding> findings, const char* rest, int max, Verdict& verdict) {
  std::sort(findings.begin(), findings.end(),
            [](const Finding& a, const Finding& b) { return a.score > b.score; });
  for (size_t k = 0; k < findings.size(); ++k) {
    verdict.level = std::max(verdict.level, findings[k].level);
    if (static_cast<int>(k) < max) verdict.reasons.push_back(findings[k].text);
  }
  if (static_cast<int>(findings.size()) > max) {
    verdict.reasons.push_back(
        absl::StrCat(findings.size() - static_cast<size_t>(max), " more ", rest, " like these"));
  }
}

}  // namespace

Verdict AssessCalibration(const CalibrationResult& result, const VerdictLimits& limits) {
  Verdict verdict;
  std::vector<Finding> delays, pairs, noise;
  for (const DeviceDelay& d : result.devices) {
    const double off = d.delay_ticks - limits.nominal_delay_ticks;
    if (std::abs(off) <= limits.suspect_delay_offset_ticks) continue;
    const bool bad = std::abs(off) > limits.bad_delay_offset_ticks;
    delays.push_back({std::abs(off), bad ? VerdictLevel::kBad : VerdictLevel::kSuspect,
                      absl::StrFormat("device %s: delay %.1f ticks is %+.0f ticks from the "
                                      "nominal %.0f (plausible within +-%.0f)",
                                      d.id, d.delay_ticks, off, limits.nominal_delay_ticks,
                                      limits.suspect_delay_offset_ticks)});
  }
  for (const PairReport& p : result.pairs) {
    const double e = std::abs(p.median_error_after_m);
    if (e > limits.suspect_pair_error_m) {
      const bool bad = e > limits.bad_pair_error_m;
      pairs.push_back(
          {e, bad ? VerdictLevel::kBad : VerdictLevel::kSuspect,
           absl::StrFormat("pair %s->%s: median range error %+.3f m after calibration (expected "
                           "within %.2f m): its reference distance %.3f m disagrees with the "
                           "other pairs",
                           p.initiator, p.responder, p.median_error_after_m,
                           limits.suspect_pair_error_m, p.reference_m)});
    }
    const double spread_limit = limits.suspect_noise_factor * limits.expected_noise_m;
    if (p.robust_std_after_m > spread_limit) {
      noise.push_back({p.robust_std_after_m, VerdictLevel::kSuspect,
                       absl::StrFormat("pair %s->%s: residual spread %.3f m (robust sd) against "
                                       "an expected ranging noise of %.2f m: NLOS, multipath or "
                                       "a moving device",
                                       p.initiator, p.responder, p.robust_std_after_m,
                                       limits.expected_noise_m)});
    }
  }
  const int max = limits.max_reasons_per_check;
  Report(std::move(delays), "devices", max, verdict);
  Report(std::move(pairs), "pairs", max, verdict);
  Report(std::move(noise), "noisy pairs", max, verdict);
  return verdict;
}

}  // namespace uwb::calibration
