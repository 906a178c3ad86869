#include "server/core/calibration/pso.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

namespace uwb::calibration {
namespace {

class Uniform01 {
 public:
  explicit Uniform01(uint64_t seed) : engine_(seed) {}
  double operator()() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }

 private:
  std::mt19937_64 engine_;
};

}  // namespace

uint64_t MixSeed(uint64_t seed, uint64_t index) {
  uint64_t z = seed + 0x9e3779b97f4a7c15ULL * (index + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

PsoResult MinimizePso(const PsoObjective& f, const Eigen::VectorXd& lo, const Eigen::VectorXd& hi,
                      const PsoParams& params) {
  const Eigen::Index dims = lo.size();
  const int n = std::max(1, params.particles);
  Uniform01 uniform(params.seed);
  const Eigen::VectorXd width = hi - lo;
  const Eigen::VectorXd vmax = params.max_velocity_fraction * width;

  Eigen::MatrixXd x(dims, n), v(dims, n), pbest(dims, n);
  Eigen::VectorXd pbest_value(n);
  PsoResult result;
  result.x = lo;
  result.value = std::numeric_limits<double>::infinity();
  Eigen::VectorXd probe(dims);
  auto evaluate = [&](const Eigen::VectorXd& at) {
    ++result.evaluations;
    return f(at);
  };
  for (int i = 0; i < n; ++i) {
    for (Eigen::Index d = 0; d < dims; ++d) {
      x(d, i) = lo(d) + width(d) * uniform();
      v(d, i) = (uniform() - 0.5) * width(d);
    }
    probe = x.col(i);
    pbest.col(i) = x.col(i);
    pbest_value(i) = evaluate(probe);
    if (pbest_value(i) < result.value) {
      result.value = pbest_value(i);
      result.x = probe;
    }
  }

  int stalled = 0;
  for (int it = 0; it < params.max_iterations; ++it) {
    result.iterations = it + 1;
    const Eigen::VectorXd previous_best = result.x;
    for (int i = 0; i < n; ++i) {
      for (Eigen::Index d = 0; d < dims; ++d) {
        double vel = params.inertia * v(d, i) +
                     params.cognitive * uniform() * (pbest(d, i) - x(d, i)) +
                     params.social * uniform() * (result.x(d) - x(d, i));
        vel = std::clamp(vel, -vmax(d), vmax(d));
        double pos = x(d, i) + vel;
        if (pos < lo(d) || pos > hi(d)) {
          pos = std::clamp(pos, lo(d), hi(d));
          vel = 0;
        }
        x(d, i) = pos;
        v(d, i) = vel;
      }
      probe = x.col(i);
      const double value = evaluate(probe);
      if (value < pbest_value(i)) {
        pbest_value(i) = value;
        pbest.col(i) = probe;
        if (value < result.value) {
          result.value = value;
          result.x = probe;
        }
      }
    }
    double spread = 0;
    for (int i = 0; i < n; ++i) {
      spread = std::max(spread, (x.col(i) - result.x).cwiseAbs().maxCoeff());
    }
    if (spread < params.position_tolerance) break;
    double memory_spread = 0;
    for (int i = 0; i < n; ++i) {
      memory_spread = std::max(memory_spread, (pbest.col(i) - result.x).cwiseAbs().maxCoeff());
    }
    const double moved = (result.x - previous_best).cwiseAbs().maxCoeff();
    const bool agreed = memory_spread < params.position_tolerance;
    stalled = agreed && moved < params.position_tolerance ? stalled + 1 : 0;
    if (stalled >= params.stall_iterations) break;
  }
  return result;
}

}  // namespace uwb::calibration
