#include "server/core/calibration/problem.h"

#include <cmath>
#include <limits>

#include "Eigen/Dense"
#include "server/core/ds_twr.h"

namespace uwb::calibration {

bool CalibrationProblem::Cancelled() const {
  return options->cancel != nullptr && options->cancel->load(std::memory_order_relaxed);
}

void CalibrationProblem::Report(const char* stage, int64_t done, int64_t total) const {
  if (options->progress) options->progress(Progress{stage, done, total});
}

absl::StatusOr<MethodOutput> SolvePairSums(const CalibrationProblem& problem,
                                           const std::vector<double>& pair_sum_ticks,
                                           const std::vector<double>& weights,
                                           const std::vector<double>* pair_variances,
                                           const std::vector<double>* pair_biases) {
  const int m = problem.device_count();
  const size_t pairs = problem.pairs.size();
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(m, m);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(m);
  for (size_t p = 0; p < pairs; ++p) {
    const int a = problem.pairs[p].a, b = problem.pairs[p].b;
    const double w = weights[p];
    h(a, a) += w;
    h(b, b) += w;
    h(a, b) += w;
    h(b, a) += w;
    g(a) += w * pair_sum_ticks[p];
    g(b) += w * pair_sum_ticks[p];
  }
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(h);
  if (ldlt.info() != Eigen::Success ||
      ldlt.vectorD().minCoeff() <= 1e-12 * h.diagonal().maxCoeff()) {
    return absl::FailedPreconditionError(
        "the pair sums do not determine the individual delays (singular normal equations)");
  }
  MethodOutput out;
  out.delay_ticks = ldlt.solve(g);
  out.stderr_ticks = Eigen::VectorXd::Constant(m, std::numeric_limits<double>::quiet_NaN());
  if (pair_variances != nullptr) {
    Eigen::MatrixXd b = Eigen::MatrixXd::Zero(m, m);
    for (size_t p = 0; p < pairs; ++p) {
      const int a = problem.pairs[p].a, c = problem.pairs[p].b;
      const double v = weights[p] * weights[p] * (*pair_variances)[p];
      b(a, a) += v;
      b(c, c) += v;
      b(a, c) += v;
      b(c, a) += v;
    }
    const Eigen::MatrixXd left = ldlt.solve(b);
    const Eigen::MatrixXd cov = ldlt.solve(left.transpose());
    Eigen::VectorXd variance = cov.diagonal().cwiseMax(0.0);
    if (pair_biases != nullptr) {
      Eigen::VectorXd gb = Eigen::VectorXd::Zero(m);
      for (size_t p = 0; p < pairs; ++p) {
        gb(problem.pairs[p].a) += weights[p] * (*pair_biases)[p];
        gb(problem.pairs[p].b) += weights[p] * (*pair_biases)[p];
      }
      variance += ldlt.solve(gb).cwiseAbs2();
    }
    out.stderr_ticks = variance.cwiseSqrt();
  } else if (static_cast<int>(pairs) > m) {
    double weighted_sq = 0;
    for (size_t p = 0; p < pairs; ++p) {
      const double r = pair_sum_ticks[p] - out.delay_ticks(problem.pairs[p].a) -
                       out.delay_ticks(problem.pairs[p].b);
      weighted_sq += weights[p] * r * r;
    }
    const double variance = weighted_sq / static_cast<double>(static_cast<int>(pairs) - m);
    const Eigen::MatrixXd cov = ldlt.solve(Eigen::MatrixXd::Identity(m, m)) * variance;
    out.stderr_ticks = cov.diagonal().cwiseMax(0.0).cwiseSqrt();
  }
  return out;
}

absl::StatusOr<PairResiduals> ReferencedResiduals(const CalibrationProblem& problem) {
  const size_t pairs = problem.pairs.size();
  PairResiduals out;
  out.offset.assign(pairs + 1, 0);
  for (size_t p = 0; p < pairs; ++p) {
    out.offset[p + 1] = out.offset[p] + problem.pairs[p].data->samples.size();
  }
  out.y.resize(out.offset[pairs]);
  for (size_t p = 0; p < pairs; ++p) {
    if (problem.Cancelled()) return absl::CancelledError("calibration cancelled");
    const SolvePair& pair = problem.pairs[p];
    const std::vector<PairSample>& s = pair.data->samples;
    for (size_t k = 0; k < s.size(); ++k) {
      out.y[out.offset[p] + k] =
          static_cast<float>(AdsTofTicks(s[k].Intervals()) - problem.ReferenceTofTicks(pair, k));
    }
  }
  return out;
}

void AddPairTerm(const CalibrationProblem& problem, size_t p, double w, Eigen::MatrixXd& mat) {
  const int a = problem.pairs[p].a, b = problem.pairs[p].b;
  mat(a, a) += 0.25 * w;
  mat(b, b) += 0.25 * w;
  mat(a, b) += 0.25 * w;
  mat(b, a) += 0.25 * w;
}

Eigen::VectorXd SandwichStandardErrors(const Eigen::MatrixXd& hessian,
                                       const Eigen::MatrixXd& scores,
                                       const Eigen::MatrixXd& fallback) {
  Eigen::LDLT<Eigen::MatrixXd> hinv(hessian);
  if (hinv.info() != Eigen::Success || hinv.vectorD().minCoeff() <= 0) hinv.compute(fallback);
  const Eigen::MatrixXd left = hinv.solve(scores);
  const Eigen::MatrixXd cov = hinv.solve(left.transpose());
  return cov.diagonal().cwiseMax(0.0).cwiseSqrt();
}

}  // namespace uwb::calibration
