// Particle swarm optimisation (Kennedy & Eberhart, with Clerc & Kennedy's constriction
// coefficients) over a box: the paper minimises its objective (11) with it. Deterministic given
// the seed (uniform variates are derived from mt19937_64 bits, not std:: distributions).
// Pure function of its arguments; thread-safe if the objective is.
#pragma once

#include <cstdint>
#include <functional>

#include "Eigen/Core"

namespace uwb::calibration {

struct PsoParams {
  int particles = 12;
  int max_iterations = 300;
  // Constriction form: v <- w v + c1 r1 (pbest - x) + c2 r2 (gbest - x), with chi = 0.7298 and
  // phi = 4.1 split evenly (c1 = c2 = 0.7298 * 2.05), which converges without velocity clamps.
  double inertia = 0.7298;
  double cognitive = 1.49618;
  double social = 1.49618;
  double max_velocity_fraction = 0.5;  // of the box width, per dimension
  // Converged when every particle is within this of the swarm's best (per dimension, in the
  // objective's units of x; for T_dAB: ticks) ...
  double position_tolerance = 1e-3;
  // ... or when every particle's own best is within position_tolerance of the swarm's best and
  // that best has moved less than it for this many iterations (the swarm agrees and only
  // oscillates). A stall of the best alone is no convergence: on a wide, flat box the swarm's
  // best can sit still for dozens of iterations far from the minimum.
  int stall_iterations = 25;
  uint64_t seed = 1;
};

struct PsoResult {
  Eigen::VectorXd x;
  double value = 0;
  int iterations = 0;
  int64_t evaluations = 0;
};

using PsoObjective = std::function<double(const Eigen::VectorXd&)>;

// Minimises `f` over [lo, hi] (per dimension; lo <= hi). Particles start uniform in the box with
// uniform velocities of up to half its width; positions leaving the box are clamped to it and
// that velocity component zeroed.
PsoResult MinimizePso(const PsoObjective& f, const Eigen::VectorXd& lo, const Eigen::VectorXd& hi,
                      const PsoParams& params);

// A well-mixed seed for sub-problem `index` of a run seeded `seed` (splitmix64), so results do
// not depend on how sub-problems are spread over threads.
uint64_t MixSeed(uint64_t seed, uint64_t index);

}  // namespace uwb::calibration
