// The paper's method: its per-pair objective (11) against the core's eq. (9), and PSO against
// the objective's closed-form minimiser (a weighted median).
#include "server/core/calibration/paper_method.h"

#include <cmath>

#include "gtest/gtest.h"
#include "server/core/ds_twr.h"
#include "tests/calibration/sim_fixture.h"

namespace uwb::calibration {
namespace {

CalibrationDataset PaperJigDataset(uint64_t seed, int samples) {
  sim::JigParams jig;
  jig.samples_per_pair = samples;
  sim::RadioParams radio;
  radio.nlos_fraction = 0.1;  // make the L1 objective's robustness matter
  return simfix::FeedDataset(sim::SimulateJig(jig, {}, radio, seed), *Reference::Parse("jig:2"));
}

const double kTicksPerM = MetersToTicks(1.0);

TEST(PaperMethodTest, FactoredEq9EqualsTheCoreEstimator) {
  const CalibrationDataset data = PaperJigDataset(1, 50);
  const PairData& pair = data.pairs()[0];
  const PairL1Objective objective(pair, kTicksPerM);
  for (size_t k = 0; k < pair.samples.size(); ++k) {
    for (double t : {0.0, 65'000.0, 65'744.0, 70'000.0}) {
      EXPECT_NEAR(objective.CorrectedTofTicks(k, t),
                  DelayCorrectedAdsTofTicks(pair.samples[k].Intervals(), t), 1e-6);
    }
  }
}

TEST(PaperMethodTest, ZeroErrorDelayZeroesTheSampleError) {
  const CalibrationDataset data = PaperJigDataset(2, 30);
  const PairL1Objective objective(data.pairs()[1], kTicksPerM);
  const double tau = 2.0 * kTicksPerM;
  for (size_t k = 0; k < objective.size(); ++k) {
    EXPECT_NEAR(objective.CorrectedTofTicks(k, objective.ZeroErrorDelayTicks(k)), tau, 1e-6);
  }
}

TEST(PaperMethodTest, PsoFindsTheClosedFormMinimiserOnEveryPair) {
  for (uint64_t seed : {1, 2, 3}) {
    const CalibrationDataset data = PaperJigDataset(seed, 901);  // odd: a unique median
    for (size_t p = 0; p < data.pairs().size(); ++p) {
      const PairL1Objective objective(data.pairs()[p], kTicksPerM);
      const double exact = objective.ClosedFormMinimizer();
      const PairDelayFit fit = FitPairDelayPso(objective, PsoParams{}, MixSeed(seed, p));
      SCOPED_TRACE(::testing::Message() << "seed " << seed << " pair " << p);
      // Tolerance: the PSO's position tolerance (1e-3 tick) with margin.
      EXPECT_NEAR(fit.pair_delay_ticks, exact, 0.01)
          << "PSO " << fit.pair_delay_ticks << " vs closed form " << exact;
      EXPECT_LE(objective(exact), fit.objective_ticks + 1e-12);
      EXPECT_LE(fit.objective_ticks - objective(exact), 1e-4);
      // The closed form is a minimum: both sides are worse.
      EXPECT_LT(objective(exact), objective(exact - 0.05));
      EXPECT_LT(objective(exact), objective(exact + 0.05));
      EXPECT_GT(fit.iterations, 0);
    }
  }
}

}  // namespace
}  // namespace uwb::calibration
