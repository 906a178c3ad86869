// The paper's method (Gui et al. 2018, corrected): per pair, the total delay T_dAB that
// minimises objective (11), the mean absolute error of the delay-corrected ADS-TWR distance
// (9), found by particle swarm optimisation; then individual delays by least squares (14).
// Exposed for tests: the per-pair objective, its closed-form minimiser, the PSO fit.
// Immutable after construction; thread-safe for reading.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "server/core/calibration/dataset.h"
#include "server/core/calibration/pso.h"

namespace uwb::calibration {

// Objective (11) of one pair as a function of T_dAB, in ticks of time of flight (the paper's
// metres are this times c; the minimiser is the same). Per sample it keeps eq. (9) factored as
// (n0 - p T - T^2) / (s + 2 T) with n0 = R1 R2 - P1 P2, p = P1 + P2, s = R1 + R2 + P1 + P2,
// which DelayCorrectedAdsTofTicks computes term by term (tested equal).
class PairL1Objective {
 public:
  PairL1Objective(const PairData& pair, double ticks_per_m);

  // (1/n) sum_k |reference ToF_k - eq9_k(T_dAB)|.
  double operator()(double pair_delay_ticks) const;
  // eq. (9) of sample k at T_dAB.
  double CorrectedTofTicks(size_t k, double pair_delay_ticks) const {
    return (n0_[k] - psum_[k] * pair_delay_ticks - pair_delay_ticks * pair_delay_ticks) /
           (s_[k] + 2.0 * pair_delay_ticks);
  }
  // The T_dAB at which sample k's error vanishes (eq. (9) is decreasing in T_dAB).
  double ZeroErrorDelayTicks(size_t k) const;
  // [min_k, max_k] of ZeroErrorDelayTicks: the minimiser lies inside. The PSO's search box.
  std::pair<double, double> Bracket() const;
  // A bracket of the minimiser a few ticks wide: the order statistics of the T_k that must
  // enclose the weighted median given the spread of the weights over the full Bracket() (the
  // median index moves by at most n (1 - w_min / w_max) / 2), one more on each side. NLOS
  // outliers widen Bracket() to hundreds of ticks; this one stays at the noise of the median.
  std::pair<double, double> MinimizerBracket() const;
  // Standard error of the minimiser (ticks) from the order statistics of the T_k
  // (McKean-Schrader: the distribution-free 95 % interval of a median over 2 x 1.96), so it
  // reflects the actual, NLOS-skewed distribution rather than a Gaussian model.
  double MinimizerStdErrorTicks() const;
  // How far NLOS has pulled the minimiser (ticks, >= 0 up to noise): the median minus the centre
  // of the line-of-sight samples. Excess path only ever lengthens a range, so NLOS samples sit
  // on one side (larger T_k) and shift the median by about sigma Phi^-1(0.5 / (1 - eps)) at an
  // NLOS fraction eps -- with 20 % NLOS and a few hundred samples several times its standard
  // error, and the same sign on every pair. The LOS centre: the median of the samples within
  // 3 sigma of the current centre, sigma from the spread below it (the side NLOS cannot reach),
  // iterated from the median. 0 with fewer than 8 samples.
  double NlosShiftTicks() const;
  // The exact minimiser: each term is ~|e_k'| |T - T_k|, so (11) is minimised at the median of
  // the T_k weighted by |d eq9_k / dT| (equal to ~1e-6 here; computed anyway).
  double ClosedFormMinimizer() const;
  // The interval of minimisers around ClosedFormMinimizer(): with an even sample count (11) is
  // flat to ~1e-6 relative between the two middle T_k, so any point there is a minimum (to
  // `tolerance_ticks` of objective); with an odd count, the closed form alone.
  std::pair<double, double> MinimizerInterval(double tolerance_ticks = 1e-7) const;
  size_t size() const { return tau_.size(); }

 private:
  std::vector<double> SortedZeroErrorDelays() const;

  std::vector<double> n0_, psum_, s_, tau_;
};

struct PairDelayFit {
  double pair_delay_ticks = 0;
  double objective_ticks = 0;
  int iterations = 0;
};

// PSO over MinimizerBracket() (widened by 0.5 tick) with `params`, seeded `seed`.
PairDelayFit FitPairDelayPso(const PairL1Objective& objective, const PsoParams& params,
                             uint64_t seed);

}  // namespace uwb::calibration
