// The baselines: `none` (registers at 0), `rough` (DecaWave's default for every device) and
// `official` (Horvath et al. 2017 / DecaWave APS014). The official method fits the SDS-TWR
// model, SDS ToF = ToF + (T_dA + T_dB) / 2, which is linear in the delays: per pair the mean of
// 2 (SDS - reference ToF) estimates T_dA + T_dB, and least squares over the pairs (one
// equation per pair, as APS014 does) gives each device. SDS-TWR ignores the crystal offsets
// that asymmetric replies expose, so its pair sums carry a drift bias the ADS-based methods
// do not.
#include <limits>

#include "server/core/antenna_delay.h"
#include "server/core/calibration/problem.h"
#include "server/core/ds_twr.h"

namespace uwb::calibration {

absl::StatusOr<MethodOutput> SolveNone(const CalibrationProblem& problem) {
  MethodOutput out;
  out.delay_ticks = Eigen::VectorXd::Zero(problem.device_count());
  out.stderr_ticks =
      Eigen::VectorXd::Constant(problem.device_count(), std::numeric_limits<double>::quiet_NaN());
  return out;
}

absl::StatusOr<MethodOutput> SolveRough(const CalibrationProblem& problem) {
  MethodOutput out;
  out.delay_ticks = Eigen::VectorXd::Constant(problem.device_count(), kDefaultTotalDelayTicks);
  out.stderr_ticks =
      Eigen::VectorXd::Constant(problem.device_count(), std::numeric_limits<double>::quiet_NaN());
  return out;
}

absl::StatusOr<MethodOutput> SolveOfficial(const CalibrationProblem& problem) {
  const size_t pairs = problem.pairs.size();
  std::vector<double> pair_sum(pairs), weights(pairs, 1.0);
  for (size_t p = 0; p < pairs; ++p) {
    if (problem.Cancelled()) return absl::CancelledError("calibration cancelled");
    const SolvePair& pair = problem.pairs[p];
    double sum = 0;
    for (size_t k = 0; k < pair.data->samples.size(); ++k) {
      sum += SdsTofTicks(pair.data->samples[k].Intervals()) - problem.ReferenceTofTicks(pair, k);
    }
    pair_sum[p] = 2.0 * sum / static_cast<double>(pair.data->samples.size());
    problem.Report("official pairs", static_cast<int64_t>(p + 1), static_cast<int64_t>(pairs));
  }
  return SolvePairSums(problem, pair_sum, weights);
}

}  // namespace uwb::calibration
