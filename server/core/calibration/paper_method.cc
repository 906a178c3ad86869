#include "server/core/calibration/paper_method.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numeric>
#include <thread>

#include "server/core/calibration/problem.h"

namespace uwb::calibration {

PairL1Objective::PairL1Objective(const PairData& pair, double ticks_per_m) {
  const size_t n = pair.samples.size();
  n0_.resize(n);
  psum_.resize(n);
  s_.resize(n);
  tau_.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const DsTwrIntervals i = pair.samples[k].Intervals();
    // R1 R2 - P1 P2 = P1 b + P2 a + a b, exact factors (see ds_twr.h).
    const double a = static_cast<double>(i.round1 - i.reply1);
    const double b = static_cast<double>(i.round2 - i.reply2);
    const double p1 = static_cast<double>(i.reply1), p2 = static_cast<double>(i.reply2);
    n0_[k] = p1 * b + p2 * a + a * b;
    psum_[k] = p1 + p2;
    s_[k] = static_cast<double>(i.round1 + i.round2 + i.reply1 + i.reply2);
    tau_[k] = pair.ReferenceM(k) * ticks_per_m;
  }
}

double PairL1Objective::operator()(double t) const {
  const size_t n = tau_.size();
  double sum = 0;
  for (size_t k = 0; k < n; ++k) {
    sum += std::abs(tau_[k] - (n0_[k] - psum_[k] * t - t * t) / (s_[k] + 2.0 * t));
  }
  return sum / static_cast<double>(n);
}

double PairL1Objective::ZeroErrorDelayTicks(size_t k) const {
  // (n0 - p T - T^2) = tau (s + 2 T)  <=>  T^2 + (p + 2 tau) T + (tau s - n0) = 0; the positive
  // root in the cancellation-free form 2 c / (-b - sqrt(b^2 - 4 c)) with c = tau s - n0 < 0.
  const double bq = psum_[k] + 2.0 * tau_[k];
  const double cq = tau_[k] * s_[k] - n0_[k];
  return -2.0 * cq / (bq + std::sqrt(bq * bq - 4.0 * cq));
}

std::pair<double, double> PairL1Objective::Bracket() const {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (size_t k = 0; k < size(); ++k) {
    const double t = ZeroErrorDelayTicks(k);
    lo = std::min(lo, t);
    hi = std::max(hi, t);
  }
  return {lo, hi};
}

std::vector<double> PairL1Objective::SortedZeroErrorDelays() const {
  std::vector<double> t(size());
  for (size_t k = 0; k < size(); ++k) t[k] = ZeroErrorDelayTicks(k);
  std::sort(t.begin(), t.end());
  return t;
}

std::pair<double, double> PairL1Objective::MinimizerBracket() const {
  const std::vector<double> t = SortedZeroErrorDelays();
  const size_t n = t.size();
  // |d eq9_k / dT| over the full bracket (it is monotone in T between the ends).
  double w_min = std::numeric_limits<double>::infinity(), w_max = 0;
  for (size_t k = 0; k < n; ++k) {
    for (double at : {t.front(), t.back()}) {
      const double den = s_[k] + 2.0 * at;
      const double num = n0_[k] - psum_[k] * at - at * at;
      const double w = std::abs((-psum_[k] - 2.0 * at) * den - 2.0 * num) / (den * den);
      w_min = std::min(w_min, w);
      w_max = std::max(w_max, w);
    }
  }
  const double rho = w_max > 0 ? w_min / w_max : 1.0;
  const double half = 0.5 * static_cast<double>(n) * rho;
  const auto lo = static_cast<int64_t>(std::floor(half)) - 1;
  const auto hi = static_cast<int64_t>(std::ceil(static_cast<double>(n) - half));
  const auto at = [&](int64_t j) {
    return t[static_cast<size_t>(std::clamp<int64_t>(j, 0, static_cast<int64_t>(n) - 1))];
  };
  return {at(lo), at(hi)};
}

double PairL1Objective::MinimizerStdErrorTicks() const {
  const std::vector<double> t = SortedZeroErrorDelays();
  const double n = static_cast<double>(t.size());
  if (t.size() < 3) return std::numeric_limits<double>::quiet_NaN();
  // c = round((n + 1) / 2 - 1.96 sqrt(n / 4)); SE = (t_(n - c + 1) - t_(c)) / (2 1.96), 1-based.
  const double c = std::max(1.0, std::round((n + 1) / 2 - 1.96 * std::sqrt(n / 4)));
  const double upper = t[static_cast<size_t>(n - c)];
  const double lower = t[static_cast<size_t>(c - 1)];
  return (upper - lower) / (2 * 1.96);
}

namespace {

// Median of a sorted, non-empty range.
double SortedMedian(std::vector<double>::const_iterator begin,
                    std::vector<double>::const_iterator end) {
  const auto n = end - begin;
  return n % 2 == 1 ? begin[n / 2] : 0.5 * (begin[n / 2 - 1] + begin[n / 2]);
}

}  // namespace

double PairL1Objective::NlosShiftTicks() const {
  const std::vector<double> t = SortedZeroErrorDelays();
  if (t.size() < 8) return 0;
  const double median = SortedMedian(t.begin(), t.end());
  double centre = median;
  for (int round = 0; round < 3; ++round) {
    const auto split = std::upper_bound(t.begin(), t.end(), centre);
    std::vector<double> below(t.begin(), split);
    for (double& x : below) x = centre - x;
    std::sort(below.begin(), below.end());
    if (below.size() < 4) break;
    const double window = 3 * 1.4826 * SortedMedian(below.begin(), below.end());
    const auto lo = std::lower_bound(t.begin(), t.end(), centre - window);
    const auto hi = std::upper_bound(t.begin(), t.end(), centre + window);
    if (hi - lo < 4) break;
    centre = SortedMedian(lo, hi);
  }
  return median - centre;
}

double PairL1Objective::ClosedFormMinimizer() const {
  const size_t n = size();
  std::vector<double> t(n);
  for (size_t k = 0; k < n; ++k) t[k] = ZeroErrorDelayTicks(k);
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t x, size_t y) { return t[x] < t[y]; });
  // Weights |d eq9_k / dT| at the candidate; refine once (they barely vary).
  double candidate = t[order[n / 2]];
  for (int round = 0; round < 2; ++round) {
    std::vector<double> w(n);
    double total = 0;
    for (size_t k = 0; k < n; ++k) {
      const double h = 1e-3;
      w[k] = std::abs(CorrectedTofTicks(k, candidate + h) - CorrectedTofTicks(k, candidate - h)) /
             (2 * h);
      total += w[k];
    }
    double acc = 0;
    for (size_t j : order) {
      acc += w[j];
      if (acc >= 0.5 * total) {
        candidate = t[j];
        break;
      }
    }
  }
  return candidate;
}

std::pair<double, double> PairL1Objective::MinimizerInterval(double tolerance_ticks) const {
  const std::vector<double> t = SortedZeroErrorDelays();
  const double exact = ClosedFormMinimizer();
  const double best = (*this)(exact);
  const size_t j = static_cast<size_t>(std::lower_bound(t.begin(), t.end(), exact) - t.begin());
  double lo = exact, hi = exact;
  if (j > 0 && (*this)(t[j - 1]) <= best + tolerance_ticks) lo = t[j - 1];
  if (j + 1 < t.size() && (*this)(t[j + 1]) <= best + tolerance_ticks) hi = t[j + 1];
  return {lo, hi};
}

PairDelayFit FitPairDelayPso(const PairL1Objective& objective, const PsoParams& params,
                             uint64_t seed) {
  const auto [lo, hi] = objective.MinimizerBracket();
  PsoParams p = params;
  p.seed = seed;
  const PsoResult r = MinimizePso([&](const Eigen::VectorXd& x) { return objective(x(0)); },
                                  Eigen::VectorXd::Constant(1, lo - 0.5),
                                  Eigen::VectorXd::Constant(1, hi + 0.5), p);
  return {r.x(0), r.value, r.iterations};
}

absl::StatusOr<MethodOutput> SolvePaper(const CalibrationProblem& problem) {
  const CalibrationOptions& options = *problem.options;
  const int64_t pairs = static_cast<int64_t>(problem.pairs.size());
  std::vector<double> pair_sum(pairs), weights(pairs, 1.0), variance(pairs), bias(pairs);
  std::vector<int> iterations(pairs, 0);
  std::atomic<int64_t> next{0}, done{0};
  std::atomic<bool> cancelled{false};
  auto work = [&](bool reporter) {
    for (int64_t p; (p = next.fetch_add(1)) < pairs;) {
      if (problem.Cancelled()) {
        cancelled = true;
        return;
      }
      const PairL1Objective objective(*problem.pairs[p].data, problem.ticks_per_m);
      const PairDelayFit fit =
          FitPairDelayPso(objective, options.pso, MixSeed(options.pso.seed, p));
      pair_sum[p] = fit.pair_delay_ticks;
      const double se = objective.MinimizerStdErrorTicks();
      variance[p] = se * se;
      bias[p] = objective.NlosShiftTicks();
      iterations[p] = fit.iterations;
      const int64_t finished = done.fetch_add(1) + 1;
      if (reporter) problem.Report("paper pso pairs", finished, pairs);
    }
  };
  int threads =
      options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency());
  threads = static_cast<int>(std::clamp<int64_t>(threads, 1, std::max<int64_t>(1, pairs)));
  std::vector<std::thread> helpers;
  for (int k = 1; k < threads; ++k) helpers.emplace_back(work, false);
  work(true);  // progress callbacks only on the calling thread
  for (std::thread& t : helpers) t.join();
  if (cancelled || problem.Cancelled()) return absl::CancelledError("calibration cancelled");
  problem.Report("paper pso pairs", pairs, pairs);
  absl::StatusOr<MethodOutput> out = SolvePairSums(problem, pair_sum, weights, &variance, &bias);
  if (out.ok()) out->iterations = std::accumulate(iterations.begin(), iterations.end(), 0);
  return out;
}

}  // namespace uwb::calibration
