// `best` with RobustParams::Model::kMEstimator (the mixture model is the default; see
// mixture_method.cc): every device jointly from every sample. Per sample k of pair (A, B) the
// delay-corrected ADS model (eq. (9) = ADS - T_dAB / 2, exact under the delay model) gives
//   y_k = ADS_k - reference ToF_k = (T_dA + T_dB) / 2 + e_k,
// linear in the delays. e_k is timestamp noise plus NLOS outliers (always positive). We minimise
// sum_k rho(e_k / s_p) with rho Cauchy (or Huber) by iteratively reweighted least squares:
//  - start: per pair the median of y (robust), least squares over pairs weighted by n_p;
//  - scale: per pair s_p = 1.4826 MAD of its residuals, shrunk towards the pooled scale with a
//    prior worth `scale_prior_samples` samples, so a pair's noise sets its weight (1 / s_p^2)
//    and pairs weigh by their sample count, never equally as in (14);
//  - IRLS: weights w_k = psi(u) / u, u = e_k / s_p; normal equations per pair summed (m x m);
//    scales are re-estimated once after the first convergence and IRLS resumed.
// Standard errors: the M-estimator sandwich H^-1 B H^-1 with H = sum psi'(u) g g^T / s^2 and
// B = sum psi(u)^2 g g^T / s^2 (g = d model / d delays), falling back to the IRLS matrix for H
// if it is not positive definite.
#include <algorithm>
#include <cmath>
#include <numeric>

#include "Eigen/Dense"
#include "server/core/calibration/problem.h"
#include "server/core/ds_twr.h"
#include "server/core/status_macros.h"

namespace uwb::calibration {
namespace {

constexpr double kMadToSigma = 1.482602218505602;

double Median(std::vector<float>& v) {
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  double m = v[mid];
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + mid));
  return m;
}

struct Loss {
  RobustParams::Loss kind;
  double c;
  double Weight(double u) const {  // psi(u) / u
    if (kind == RobustParams::Loss::kHuber) return std::abs(u) <= c ? 1.0 : c / std::abs(u);
    const double q = u / c;
    return 1.0 / (1.0 + q * q);
  }
  double Slope(double u) const {  // psi'(u)
    if (kind == RobustParams::Loss::kHuber) return std::abs(u) <= c ? 1.0 : 0.0;
    const double q2 = (u / c) * (u / c);
    return (1.0 - q2) / ((1.0 + q2) * (1.0 + q2));
  }
};

}  // namespace

// The symmetric M-estimator (RobustParams::Model::kMEstimator).
absl::StatusOr<MethodOutput> SolveMEstimator(const CalibrationProblem& problem) {
  const RobustParams& params = problem.options->robust;
  if (!(params.tuning > 0)) {
    return absl::InvalidArgumentError("robust tuning constant must be positive");
  }
  const Loss loss{params.loss, params.tuning};
  const int m = problem.device_count();
  const size_t pairs = problem.pairs.size();

  UWB_ASSIGN_OR_RETURN(PairResiduals residuals, ReferencedResiduals(problem));
  const std::vector<size_t>& offset = residuals.offset;
  const std::vector<float>& y = residuals.y;
  std::vector<double> pair_sum(pairs), pair_n(pairs);
  std::vector<float> scratch;
  for (size_t p = 0; p < pairs; ++p) {
    scratch.assign(y.begin() + static_cast<std::ptrdiff_t>(offset[p]),
                   y.begin() + static_cast<std::ptrdiff_t>(offset[p + 1]));
    pair_sum[p] = 2.0 * Median(scratch);
    pair_n[p] = static_cast<double>(offset[p + 1] - offset[p]);
  }
  UWB_ASSIGN_OR_RETURN(MethodOutput start, SolvePairSums(problem, pair_sum, pair_n));
  Eigen::VectorXd delay = start.delay_ticks;
  auto model = [&](size_t p) {
    return 0.5 * (delay(problem.pairs[p].a) + delay(problem.pairs[p].b));
  };

  std::vector<double> scale(pairs, 1.0);
  auto estimate_scales = [&] {
    std::vector<double> mad(pairs);
    double pooled_num = 0, pooled_den = 0;
    for (size_t p = 0; p < pairs; ++p) {
      const double mu = model(p);
      scratch.resize(offset[p + 1] - offset[p]);
      for (size_t k = offset[p]; k < offset[p + 1]; ++k) scratch[k - offset[p]] = y[k] - mu;
      const double centre = Median(scratch);
      for (float& r : scratch) r = std::abs(r - static_cast<float>(centre));
      mad[p] = kMadToSigma * Median(scratch);
      pooled_num += pair_n[p] * mad[p] * mad[p];
      pooled_den += pair_n[p];
    }
    // A floor keeps noiseless synthetic data (or quantised replays) from dividing by zero.
    const double pooled = std::max(std::sqrt(pooled_num / pooled_den), 1e-3);
    const double n0 = params.scale_prior_samples;
    for (size_t p = 0; p < pairs; ++p) {
      scale[p] = std::sqrt((pair_n[p] * mad[p] * mad[p] + n0 * pooled * pooled) / (pair_n[p] + n0));
    }
  };

  Eigen::MatrixXd h(m, m);
  Eigen::VectorXd g(m);
  auto add_pair = [&](Eigen::MatrixXd& mat, size_t p, double w) {
    AddPairTerm(problem, p, w, mat);
  };
  MethodOutput out;
  for (int round = 0; round < 2; ++round) {
    estimate_scales();
    for (int it = 0; it < params.max_iterations; ++it) {
      if (problem.Cancelled()) return absl::CancelledError("calibration cancelled");
      h.setZero();
      g.setZero();
      for (size_t p = 0; p < pairs; ++p) {
        const double mu = model(p), inv_s = 1.0 / scale[p];
        double w_sum = 0, wy_sum = 0;
        for (size_t k = offset[p]; k < offset[p + 1]; ++k) {
          const double w = loss.Weight((y[k] - mu) * inv_s);
          w_sum += w;
          wy_sum += w * y[k];
        }
        const double inv_s2 = inv_s * inv_s;
        add_pair(h, p, w_sum * inv_s2);
        g(problem.pairs[p].a) += 0.5 * wy_sum * inv_s2;
        g(problem.pairs[p].b) += 0.5 * wy_sum * inv_s2;
      }
      const Eigen::VectorXd next = h.ldlt().solve(g);
      const double moved = (next - delay).cwiseAbs().maxCoeff();
      delay = next;
      ++out.iterations;
      problem.Report("best irls", out.iterations, 2 * params.max_iterations);
      if (!(moved > params.tolerance_ticks)) break;
    }
  }

  // Sandwich standard errors.
  Eigen::MatrixXd hs = Eigen::MatrixXd::Zero(m, m), bs = Eigen::MatrixXd::Zero(m, m);
  h.setZero();
  for (size_t p = 0; p < pairs; ++p) {
    const double mu = model(p), inv_s = 1.0 / scale[p];
    double slope = 0, psi2 = 0, w_sum = 0;
    for (size_t k = offset[p]; k < offset[p + 1]; ++k) {
      const double u = (y[k] - mu) * inv_s;
      const double w = loss.Weight(u);
      slope += loss.Slope(u);
      psi2 += (w * u) * (w * u);
      w_sum += w;
    }
    add_pair(hs, p, slope * inv_s * inv_s);
    add_pair(bs, p, psi2 * inv_s * inv_s);
    add_pair(h, p, w_sum * inv_s * inv_s);
  }
  out.delay_ticks = delay;
  out.stderr_ticks = SandwichStandardErrors(hs, bs, h);
  return out;
}

}  // namespace uwb::calibration
