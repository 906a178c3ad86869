// Particle swarm optimisation: finds known minima, stays in its box, is deterministic.
#include "server/core/calibration/pso.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "Eigen/Dense"
#include "gtest/gtest.h"

namespace uwb::calibration {
namespace {

TEST(PsoTest, OneDimensionalL1IsMinimisedAtTheMedian) {
  std::mt19937_64 rng(7);
  std::vector<double> v(301);
  for (double& x : v) x = static_cast<double>(rng() % 100000) / 100.0;  // [0, 1000)
  std::vector<double> sorted = v;
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted[150];
  auto f = [&](const Eigen::VectorXd& x) {
    double s = 0;
    for (double vk : v) s += std::abs(x(0) - vk);
    return s / static_cast<double>(v.size());
  };
  PsoParams params;
  params.position_tolerance = 1e-6;
  const PsoResult r = MinimizePso(f, Eigen::VectorXd::Constant(1, -100),
                                  Eigen::VectorXd::Constant(1, 1100), params);
  EXPECT_NEAR(r.x(0), median, 1e-4) << "expected the median " << median;
  EXPECT_GT(r.evaluations, params.particles);
}

TEST(PsoTest, TwoDimensionalQuadraticAndBoxBoundary) {
  auto bowl = [](const Eigen::VectorXd& x) {
    return (x(0) - 3) * (x(0) - 3) + 10 * (x(1) + 2) * (x(1) + 2) + x(0) * x(1) * 0.5;
  };
  // Analytic minimum: grad = 0 -> [2 0.5; 0.5 20] x = [6; -40].
  const Eigen::Vector2d expected =
      (Eigen::Matrix2d() << 2, 0.5, 0.5, 20).finished().inverse() * Eigen::Vector2d(6, -40);
  PsoParams params;
  params.particles = 20;
  params.position_tolerance = 1e-7;
  const PsoResult r = MinimizePso(bowl, Eigen::Vector2d(-10, -10), Eigen::Vector2d(10, 10), params);
  EXPECT_NEAR(r.x(0), expected(0), 1e-4);
  EXPECT_NEAR(r.x(1), expected(1), 1e-4);
  // With the minimum outside the box, the answer is on its edge.
  const PsoResult edge =
      MinimizePso(bowl, Eigen::Vector2d(5, -10), Eigen::Vector2d(10, 10), params);
  EXPECT_NEAR(edge.x(0), 5.0, 1e-6);
}

TEST(PsoTest, SameSeedSameRunOtherSeedSameAnswer) {
  auto f = [](const Eigen::VectorXd& x) { return std::abs(x(0) - 42.125); };
  PsoParams params;
  const Eigen::VectorXd lo = Eigen::VectorXd::Constant(1, 0),
                        hi = Eigen::VectorXd::Constant(1, 100);
  const PsoResult a = MinimizePso(f, lo, hi, params);
  const PsoResult b = MinimizePso(f, lo, hi, params);
  params.seed = 99;
  const PsoResult c = MinimizePso(f, lo, hi, params);
  EXPECT_EQ(a.x(0), b.x(0));
  EXPECT_EQ(a.evaluations, b.evaluations);
  EXPECT_NEAR(c.x(0), 42.125, 1e-3);
  EXPECT_NE(MixSeed(1, 0), MixSeed(1, 1));
}

}  // namespace
}  // namespace uwb::calibration
