#include "client/sim/evaluate.h"

#include <cmath>
#include <map>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/core/dw1000_time.h"
#include "server/core/status_macros.h"

namespace uwb::sim {
namespace {

// Running mean and variance (Welford), numerically stable over millions of samples.
struct Moments {
  int64_t n = 0;
  double mean = 0;
  double m2 = 0;
  void Add(double x) {
    ++n;
    const double delta = x - mean;
    mean += delta / static_cast<double>(n);
    m2 += delta * (x - mean);
  }
  double Std() const { return n > 1 ? std::sqrt(m2 / static_cast<double>(n - 1)) : 0.0; }
};

struct PairAccumulator {
  int64_t rejected = 0;
  Moments uncalibrated, ads, sds;
};

}  // namespace

absl::StatusOr<std::vector<PairEvaluation>> EvaluateAgainstTruth(
    const std::vector<RangingSample>& samples, const Truth& truth, const IntervalLimits& limits) {
  const double c = truth.speed_of_light_mps;
  std::map<std::pair<std::string, std::string>, PairAccumulator> pairs;
  for (const RangingSample& s : samples) {
    const TruthDevice* a = truth.Find(s.initiator);
    const TruthDevice* b = truth.Find(s.responder);
    if (a == nullptr || b == nullptr) {
      return absl::NotFoundError(absl::StrCat("sample ", s.initiator, " -> ", s.responder,
                                              " names a device the truth does not know"));
    }
    PairAccumulator& acc = pairs[{s.initiator, s.responder}];
    const DsTwrIntervals i = ComputeIntervals(s.timestamps);
    if (!ValidateIntervals(i, limits).ok()) {
      ++acc.rejected;
      continue;
    }
    UWB_ASSIGN_OR_RETURN(double distance,
                         truth.DistanceM(s.initiator, s.responder, s.time_ns.value_or(0)));
    const double pair_delay = a->delay_ticks + b->delay_ticks;
    acc.uncalibrated.Add(TicksToMeters(AdsTofTicks(i), c) - distance);
    acc.ads.Add(TicksToMeters(DelayCorrectedAdsTofTicks(i, pair_delay), c) - distance);
    acc.sds.Add(TicksToMeters(SdsTofTicks(i) - pair_delay / 2, c) - distance);
  }
  std::vector<PairEvaluation> out;
  for (const auto& [pair, acc] : pairs) {
    out.push_back({pair.first, pair.second, acc.ads.n, acc.rejected, acc.uncalibrated.mean,
                   acc.ads.mean, acc.ads.Std(), acc.sds.mean});
  }
  return out;
}

std::string FormatEvaluation(const std::vector<PairEvaluation>& pairs) {
  std::string out =
      absl::StrFormat("%-12s %7s %8s %12s %14s %12s %14s\n", "pair", "samples", "rejected",
                      "no cal (m)", "ADS true (mm)", "ADS std (mm)", "SDS true (mm)");
  for (const PairEvaluation& p : pairs) {
    absl::StrAppend(
        &out, absl::StrFormat("%-12s %7d %8d %12.2f %14.2f %12.2f %14.2f\n",
                              absl::StrCat(p.initiator, "->", p.responder), p.samples, p.rejected,
                              p.uncalibrated_mean_error_m, 1e3 * p.ads_true_delay_mean_error_m,
                              1e3 * p.ads_true_delay_std_m, 1e3 * p.sds_true_delay_mean_error_m));
  }
  return out;
}

}  // namespace uwb::sim
