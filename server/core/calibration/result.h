// What a calibration produces, as the engine returns it, the store keeps it and the API reports
// it: per device total delays, per pair errors before and after (the paper's Table 1), the pairs
// left out and why, sample counts, and the quality verdict. One type from the solver to the
// wire.
// Plain values; thread-compatible.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/core/calibration/methods.h"

namespace uwb::calibration {

// kNotAssessed: a result stored before verdicts existed (the engine always assesses).
enum class VerdictLevel { kGood, kSuspect, kBad, kNotAssessed };
std::string VerdictName(VerdictLevel level);  // "good", "suspect", "bad", "not assessed"
// "good", "suspect" or "bad"; INVALID_ARGUMENT naming the value otherwise.
absl::StatusOr<VerdictLevel> ParseVerdictLevel(const std::string& name);

struct Verdict {
  VerdictLevel level = VerdictLevel::kGood;
  std::vector<std::string> reasons;  // one line each, empty when good
  friend bool operator==(const Verdict&, const Verdict&) = default;
};

struct DeviceDelay {
  std::string id;
  double delay_ticks = 0;   // total T_d = T_tx + T_rx, this device's clock ticks
  double delay_ns = 0;      // the same in nanoseconds
  double stderr_ticks = 0;  // NaN where the method has none (none, rough)
  // Field-wise, where two NaN standard errors are equal (both "none").
  friend bool operator==(const DeviceDelay& a, const DeviceDelay& b) {
    const bool same_error = a.stderr_ticks == b.stderr_ticks ||
                            (a.stderr_ticks != a.stderr_ticks && b.stderr_ticks != b.stderr_ticks);
    return a.id == b.id && a.delay_ticks == b.delay_ticks && a.delay_ns == b.delay_ns && same_error;
  }
};

struct PairReport {
  std::string initiator;
  std::string responder;
  double reference_m = 0;  // mean over the pair's samples
  int64_t samples = 0;
  double mean_error_before_m = 0;  // eq. (9) with delays 0, minus the reference
  double mean_error_after_m = 0;   // eq. (9) with this method's T_dA + T_dB
  double std_after_m = 0;
  double median_error_after_m = 0;  // robust: NLOS moves the mean, not the median
  double robust_std_after_m = 0;    // 1.4826 x MAD of the errors after
  friend bool operator==(const PairReport&, const PairReport&) = default;
};

struct ExcludedPair {
  std::string initiator;
  std::string responder;
  int64_t samples = 0;
  std::string reason;
  friend bool operator==(const ExcludedPair&, const ExcludedPair&) = default;
};

struct CalibrationResult {
  Method method = Method::kNone;
  std::vector<DeviceDelay> devices;  // sorted by id
  std::vector<PairReport> pairs;     // sorted by (initiator, responder)
  std::vector<ExcludedPair> excluded_pairs;
  int64_t samples_used = 0;
  int64_t invalid_samples = 0;       // from the dataset
  int64_t unreferenced_samples = 0;  // from the dataset
  int iterations = 0;                // IRLS iterations (best); PSO iterations summed (paper)
  double speed_of_light_mps = 0;
  Verdict verdict;  // AssessCalibration with CalibrationOptions::verdict
  friend bool operator==(const CalibrationResult&, const CalibrationResult&) = default;
};

}  // namespace uwb::calibration
