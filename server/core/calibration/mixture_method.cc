// `best`: every device at once from every sample, with NLOS modelled as what it is - a positive
// range bias. Per sample k of pair p = (A, B) the delay-corrected ADS model gives
//   y_k = ADS_k - reference ToF_k = mu_p + e_k,   mu_p = (T_dA + T_dB) / 2,
// and e_k is drawn from a two-component mixture:
//   LOS  (1 - pi_p):  N(0, s_p^2)
//   NLOS pi_p:        x + N(0, s_p^2), x ~ U[0, W_p]  (density (Phi(e/s) - Phi((e-W)/s)) / W)
// A symmetric loss with a MAD scale treats a pair's NLOS as noise once it is a large share of
// the pair (one device behind a pillar): the scale inflates and the NLOS mass pulls the pair
// up. Here the NLOS share, the LOS scale and the excess range are estimated per pair by EM:
//  - start: per pair the 30 % quantile (below most NLOS), least squares over pairs by n_p;
//  - E-step: r_k = P(LOS | e_k);
//  - M-step: the delays by least squares on r_k / s_p^2 weights (one m x m solve); s_p^2 the
//    LOS-weighted residual variance, shrunk towards the pooled LOS variance with a prior of
//    `scale_prior_samples`; pi_p the mean of 1 - r_k; W_p the largest residual.
// Standard errors: the sandwich H^-1 B H^-1 of the estimating equation sum r(e) e / s^2 = 0
// (psi(e) = r(e) e / s^2, H = sum psi'(e) g g^T, B = sum psi(e)^2 g g^T, g = d mu / d delays),
// which follows the residuals' actual distribution rather than the model's.
#include <algorithm>
#include <cmath>
#include <numeric>

#include "Eigen/Dense"
#include "server/core/calibration/problem.h"
#include "server/core/ds_twr.h"
#include "server/core/status_macros.h"

namespace uwb::calibration {
namespace {

constexpr double kInvSqrt2Pi = 0.3989422804014327;

// Upper tail 1 - Phi(u), accurate far out (where Phi(u) - Phi(v) would cancel to 0).
double Q(double u) { return 0.5 * std::erfc(u * 0.7071067811865476); }
double Pdf(double u) { return kInvSqrt2Pi * std::exp(-0.5 * u * u); }

double Quantile(std::vector<float>& v, double q) {
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// One pair's mixture: responsibilities and the estimating function.
struct PairMixture {
  double sigma = 1, pi = 0.1, width = 100;

  struct Terms {
    double r, dr;  // P(LOS | e) and its derivative in e
  };
  Terms At(double e) const {
    const double u = e / sigma, uw = (e - width) / sigma;
    // 8 sigma above the LOS line nothing is LOS (and the densities below underflow).
    if (u > 8) return {0.0, 0.0};
    const double los = (1 - pi) * Pdf(u) / sigma;
    const double nlos = pi * (Q(uw) - Q(u)) / width;
    const double total = los + nlos;
    if (!(total > 1e-300)) return {e < 0 ? 1.0 : 0.0, 0.0};
    const double dlos = -u / sigma * los;
    const double dnlos = pi * (Pdf(u) - Pdf(uw)) / (sigma * width);
    return {los / total, (dlos * nlos - los * dnlos) / (total * total)};
  }
};

}  // namespace

absl::StatusOr<MethodOutput> SolveBest(const CalibrationProblem& problem) {
  const RobustParams& params = problem.options->robust;
  if (params.model == RobustParams::Model::kMEstimator) return SolveMEstimator(problem);
  const int m = problem.device_count();
  const size_t pairs = problem.pairs.size();

  UWB_ASSIGN_OR_RETURN(PairResiduals residuals, ReferencedResiduals(problem));
  const std::vector<size_t>& offset = residuals.offset;
  const std::vector<float>& y = residuals.y;
  std::vector<float> scratch;
  std::vector<double> start_sum(pairs), pair_n(pairs), start_scale(pairs);
  for (size_t p = 0; p < pairs; ++p) {
    scratch.assign(y.begin() + static_cast<std::ptrdiff_t>(offset[p]),
                   y.begin() + static_cast<std::ptrdiff_t>(offset[p + 1]));
    const double q30 = Quantile(scratch, 0.30), q05 = Quantile(scratch, 0.05);
    start_sum[p] = 2.0 * q30;
    // LOS sigma from the lower tail: q30 - q05 = 1.121 sigma for a Gaussian.
    start_scale[p] = std::max((q30 - q05) / 1.1214, 1e-3);
    pair_n[p] = static_cast<double>(offset[p + 1] - offset[p]);
  }
  UWB_ASSIGN_OR_RETURN(MethodOutput start, SolvePairSums(problem, start_sum, pair_n));
  Eigen::VectorXd delay = start.delay_ticks;
  auto model = [&](size_t p) {
    return 0.5 * (delay(problem.pairs[p].a) + delay(problem.pairs[p].b));
  };

  std::vector<PairMixture> mix(pairs);
  {
    double num = 0, den = 0;
    for (size_t p = 0; p < pairs; ++p) {
      num += pair_n[p] * start_scale[p] * start_scale[p];
      den += pair_n[p];
    }
    const double pooled = std::sqrt(num / den);
    for (size_t p = 0; p < pairs; ++p) {
      mix[p].sigma = pooled;
      const float top = *std::max_element(y.begin() + static_cast<std::ptrdiff_t>(offset[p]),
                                          y.begin() + static_cast<std::ptrdiff_t>(offset[p + 1]));
      mix[p].width = std::max(top - 0.5 * start_sum[p] + 3 * pooled, 10 * pooled);
    }
  }

  Eigen::MatrixXd h(m, m);
  Eigen::VectorXd g(m);
  auto add_pair = [&](Eigen::MatrixXd& mat, size_t p, double w) {
    AddPairTerm(problem, p, w, mat);
  };
  std::vector<double> r_sum(pairs), r_e2(pairs), e_max(pairs);
  MethodOutput out;
  for (int it = 0; it < params.max_iterations; ++it) {
    if (problem.Cancelled()) return absl::CancelledError("calibration cancelled");
    h.setZero();
    g.setZero();
    for (size_t p = 0; p < pairs; ++p) {
      const double mu = model(p);
      double rs = 0, rys = 0, re2 = 0, emax = 0;
      for (size_t k = offset[p]; k < offset[p + 1]; ++k) {
        const double e = y[k] - mu;
        const double r = mix[p].At(e).r;
        rs += r;
        rys += r * e;
        re2 += r * e * e;
        emax = std::max(emax, e);
      }
      r_sum[p] = rs;
      r_e2[p] = re2;
      e_max[p] = emax;
      const double inv_s2 = 1.0 / (mix[p].sigma * mix[p].sigma);
      add_pair(h, p, rs * inv_s2);
      // Normal equations in the delays: sum r (y - mu) g = 0 with y = mu_old + e.
      const double rhs = (rys + rs * mu) * inv_s2;
      g(problem.pairs[p].a) += 0.5 * rhs;
      g(problem.pairs[p].b) += 0.5 * rhs;
    }
    const Eigen::VectorXd next = h.ldlt().solve(g);
    // Scales, shares and widths from this E-step.
    double pooled_num = 0, pooled_den = 0;
    for (size_t p = 0; p < pairs; ++p) {
      pooled_num += r_e2[p];
      pooled_den += r_sum[p];
    }
    const double pooled2 = std::max(pooled_num / std::max(pooled_den, 1.0), 1e-6);
    const double n0 = params.scale_prior_samples;
    for (size_t p = 0; p < pairs; ++p) {
      mix[p].sigma = std::sqrt((r_e2[p] + n0 * pooled2) / (r_sum[p] + n0));
      mix[p].pi = std::clamp(1.0 - r_sum[p] / pair_n[p], 1e-3, 0.95);
      mix[p].width = std::max(e_max[p] + 3 * mix[p].sigma, 10 * mix[p].sigma);
    }
    const double moved = (next - delay).cwiseAbs().maxCoeff();
    delay = next;
    ++out.iterations;
    problem.Report("best em", out.iterations, params.max_iterations);
    if (it >= 2 && !(moved > params.tolerance_ticks)) break;
  }

  // Sandwich standard errors at the solution.
  Eigen::MatrixXd hs = Eigen::MatrixXd::Zero(m, m), bs = Eigen::MatrixXd::Zero(m, m);
  h.setZero();
  for (size_t p = 0; p < pairs; ++p) {
    const double mu = model(p), inv_s2 = 1.0 / (mix[p].sigma * mix[p].sigma);
    double slope = 0, psi2 = 0, rs = 0;
    for (size_t k = offset[p]; k < offset[p + 1]; ++k) {
      const double e = y[k] - mu;
      const PairMixture::Terms t = mix[p].At(e);
      const double psi = t.r * e * inv_s2;
      slope += (t.dr * e + t.r) * inv_s2;
      psi2 += psi * psi;
      rs += t.r * inv_s2;
    }
    add_pair(hs, p, slope);
    add_pair(bs, p, psi2);
    add_pair(h, p, rs);
  }
  out.delay_ticks = delay;
  out.stderr_ticks = SandwichStandardErrors(hs, bs, h);
  return out;
}

}  // namespace uwb::calibration
