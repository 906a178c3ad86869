// Internal to the calibration library: the part of a dataset one Calibrate() call solves (the
// devices, the usable pairs, the speed of light) and the solver entry point of each method, so
// each method lives in its own file. Read-only during a solve; thread-safe for reading.
#pragma once

#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "server/core/calibration/calibration.h"
#include "server/core/calibration/dataset.h"

namespace uwb::calibration {

struct SolvePair {
  const PairData* data = nullptr;
  int a = 0;  // compact device indices into CalibrationProblem::devices
  int b = 0;
};

struct CalibrationProblem {
  const CalibrationDataset* dataset = nullptr;
  const CalibrationOptions* options = nullptr;
  std::vector<int> devices;  // compact index -> dataset device index
  std::vector<SolvePair> pairs;
  double ticks_per_m = 0;  // time of flight in ticks per metre at the configured speed of light
  int64_t samples = 0;     // in `pairs`

  int device_count() const { return static_cast<int>(devices.size()); }
  double ReferenceTofTicks(const SolvePair& p, size_t k) const {
    return p.data->ReferenceM(k) * ticks_per_m;
  }
  bool Cancelled() const;
  void Report(const char* stage, int64_t done, int64_t total) const;
};

struct MethodOutput {
  Eigen::VectorXd delay_ticks;
  Eigen::VectorXd stderr_ticks;  // NaN where the method has none
  int iterations = 0;
};

// Least squares (14) over pairs: per pair one estimate of T_dA + T_dB with a weight; the
// delays minimise sum_p w_p (t_p - T_dA - T_dB)^2. Standard errors: with `pair_variances`
// (ticks^2 per t_p) propagated through the solve, H^-1 (sum_p w_p^2 v_p a_p a_p^T) H^-1; else
// from the weighted residual variance when there are more pairs than devices, else NaN. With
// `pair_biases` too (ticks per t_p: a systematic error the estimate is known to carry, not
// noise), their propagated sum H^-1 sum_p w_p b_p a_p is added in quadrature to each delay's
// standard error: biases shared by many pairs do not average out as noise does. Needs an
// observable graph.
absl::StatusOr<MethodOutput> SolvePairSums(const CalibrationProblem& problem,
                                           const std::vector<double>& pair_sum_ticks,
                                           const std::vector<double>& weights,
                                           const std::vector<double>* pair_variances = nullptr,
                                           const std::vector<double>* pair_biases = nullptr);

// Per sample of every pair, raw ADS-TWR ToF minus the reference ToF, ticks: pair p's samples
// are y[offset[p] .. offset[p + 1]). Float: ~0.002 tick resolution on ~3e4, far below the noise.
struct PairResiduals {
  std::vector<size_t> offset;
  std::vector<float> y;
};
// CANCELLED when the job is cancelled meanwhile.
absl::StatusOr<PairResiduals> ReferencedResiduals(const CalibrationProblem& problem);

// Adds w / 4 to the (a,a), (b,b), (a,b) and (b,a) entries of `mat` for pair p = (a, b): the
// joint methods' per-sample model depends on T_dA + T_dB with slope 1/2 each.
void AddPairTerm(const CalibrationProblem& problem, size_t p, double w, Eigen::MatrixXd& mat);

// Sandwich standard errors sqrt(diag(H^-1 B H^-1)) of an M-estimate: H the observed Hessian
// (`hessian`, or `fallback` — the expected one — when that is not positive definite), B the
// outer product of the scores (`scores`).
Eigen::VectorXd SandwichStandardErrors(const Eigen::MatrixXd& hessian,
                                       const Eigen::MatrixXd& scores,
                                       const Eigen::MatrixXd& fallback);

// One per method (none and rough in baseline_methods.cc with official).
absl::StatusOr<MethodOutput> SolveNone(const CalibrationProblem& problem);
absl::StatusOr<MethodOutput> SolveRough(const CalibrationProblem& problem);
absl::StatusOr<MethodOutput> SolveOfficial(const CalibrationProblem& problem);
absl::StatusOr<MethodOutput> SolvePaper(const CalibrationProblem& problem);
absl::StatusOr<MethodOutput> SolveBest(const CalibrationProblem& problem);  // mixture_method.cc
absl::StatusOr<MethodOutput> SolveMEstimator(const CalibrationProblem& problem);

}  // namespace uwb::calibration
