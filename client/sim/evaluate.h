// Compares a sample log against the simulator's ground truth, pair by pair: the range error
// with no calibration (registers at 0; the paper's Table 1 "No" column) and with the TRUE
// delays through the delay-corrected ADS-TWR of eq. (9) (what a perfect calibration would
// reach), plus SDS-TWR with the true delays for contrast. Pure; thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/sim/truth.h"
#include "server/core/ds_twr.h"
#include "server/core/ranging_sample.h"

namespace uwb::sim {

struct PairEvaluation {
  std::string initiator;
  std::string responder;
  int64_t samples = 0;
  int64_t rejected = 0;                  // implausible intervals, not counted in the means
  double uncalibrated_mean_error_m = 0;  // ADS-TWR, delays 0
  double ads_true_delay_mean_error_m = 0;
  double ads_true_delay_std_m = 0;
  double sds_true_delay_mean_error_m = 0;
};

// One entry per ordered (initiator, responder) pair, sorted by pair. Fails if a sample names a
// device the truth does not know.
absl::StatusOr<std::vector<PairEvaluation>> EvaluateAgainstTruth(
    const std::vector<RangingSample>& samples, const Truth& truth,
    const IntervalLimits& limits = {});

// A people-readable table of the above, one row per pair.
std::string FormatEvaluation(const std::vector<PairEvaluation>& pairs);

}  // namespace uwb::sim
