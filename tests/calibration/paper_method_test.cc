// The paper's method: its per-pair objective (11) against the core's eq. (9), and PSO against
// the objective's closed-form minimiser (a weighted median).
#include "server/core/calibration/paper_method.h"

#include <algorithm>
#include <cmath>
#include <vector>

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

// Issue 10 item 7: on a wide NLOS bracket the old stall rule stopped the swarm up to ~24 ticks
// from the minimum, and the result depended on the job's seed. Every pair, job seeds 1..5.
TEST(PaperMethodTest, PsoMatchesTheExactMinimumOnEveryPairAndJobSeed) {
  sim::JigParams jig;
  jig.devices = 10;
  jig.distance_m = 1.0;
  jig.samples_per_pair = 600;
  sim::RadioParams radio;
  radio.nlos_fraction = 0.05;
  const std::vector<CalibrationDataset> cases = {
      simfix::FeedDataset(sim::SimulateJig(jig, {}, radio, 1), *Reference::Parse("jig:1")), [] {
        const sim::Simulation site = simfix::AcceptanceSite(1);
        return simfix::FeedDataset(
            site, *Reference::Parse("surveyed", simfix::SurveyedPositions(site.truth)));
      }()};
  for (size_t c = 0; c < cases.size(); ++c) {
    for (size_t p = 0; p < cases[c].pairs().size(); ++p) {
      const PairL1Objective objective(cases[c].pairs()[p], kTicksPerM);
      // Even sample counts: (11) is flat between the two middle T_k; any point there is exact.
      const auto [lo, hi] = objective.MinimizerInterval();
      for (uint64_t job_seed = 1; job_seed <= 5; ++job_seed) {
        const double x =
            FitPairDelayPso(objective, PsoParams{}, MixSeed(job_seed, p)).pair_delay_ticks;
        const double gap = std::max({0.0, lo - x, x - hi});
        EXPECT_LE(gap, 0.05) << "case " << c << " pair " << p << " job seed " << job_seed
                             << ": PSO " << x << ", exact minimisers [" << lo << ", " << hi << "]";
      }
    }
  }
}

TEST(PaperMethodTest, MinimizerBracketEnclosesTheExactMinimiser) {
  const CalibrationDataset data = PaperJigDataset(4, 300);
  for (const PairData& pair : data.pairs()) {
    const PairL1Objective objective(pair, kTicksPerM);
    const auto [lo, hi] = objective.MinimizerBracket();
    const double exact = objective.ClosedFormMinimizer();
    EXPECT_LE(lo, exact);
    EXPECT_GE(hi, exact);
    EXPECT_LT(hi - lo, 0.2 * (objective.Bracket().second - objective.Bracket().first))
        << "bracket [" << lo << ", " << hi << "] barely narrower than the full one";
  }
}

// The median of one-sided NLOS samples is pulled up by the same amount on every pair, so the
// paper's standard errors must carry that shift: NlosShiftTicks estimates it.
TEST(PaperMethodTest, NlosShiftEstimatesHowFarTheMedianWasPulled) {
  for (double nlos : {0.0, 0.2}) {
    for (uint64_t seed : {1, 2, 3}) {
      sim::JigParams jig;
      jig.samples_per_pair = 2000;
      sim::RadioParams radio;
      radio.nlos_fraction = nlos;
      const sim::Simulation sim = sim::SimulateJig(jig, {}, radio, seed);
      const CalibrationDataset data = simfix::FeedDataset(sim, *Reference::Parse("jig:2"));
      for (const PairData& pair : data.pairs()) {
        const PairL1Objective objective(pair, kTicksPerM);
        const double true_sum = sim.truth.Find(data.device_ids()[pair.initiator])->delay_ticks +
                                sim.truth.Find(data.device_ids()[pair.responder])->delay_ticks;
        const double pulled = objective.ClosedFormMinimizer() - true_sum;
        const double se = objective.MinimizerStdErrorTicks();
        SCOPED_TRACE(::testing::Message() << "NLOS " << nlos << " seed " << seed << " pulled "
                                          << pulled << " se " << se);
        if (nlos == 0) {
          EXPECT_LT(std::abs(objective.NlosShiftTicks()), 1.0 * se);
        } else {
          EXPECT_GT(pulled, 3 * se) << "the case must matter";
          EXPECT_NEAR(objective.NlosShiftTicks(), pulled, 3 * se);
        }
      }
    }
  }
}

// With the shift in its standard errors the paper's delays are within 3 of them at 20 % NLOS
// (before: the median's shift alone was 3-6 standard errors on most devices).
TEST(PaperMethodTest, StandardErrorsCoverTheNlosShift) {
  sim::SiteParams site;
  site.anchors = 12;
  site.tags = 0;
  site.anchor_samples_min = 100;
  site.anchor_samples_max = 300;
  sim::RadioParams radio;
  radio.nlos_fraction = 0.2;
  const sim::Simulation sim = sim::SimulateSite(site, sim::FleetParams{}, radio, 7);
  const CalibrationDataset data =
      simfix::FeedDataset(sim, *Reference::Parse("surveyed", simfix::SurveyedPositions(sim.truth)));
  absl::StatusOr<CalibrationResult> r = Calibrate(data, Method::kPaper);
  ASSERT_TRUE(r.ok()) << r.status();
  for (const DeviceDelay& d : r->devices) {
    const double error = d.delay_ticks - sim.truth.Find(d.id)->delay_ticks;
    EXPECT_LE(std::abs(error), 3 * d.stderr_ticks)
        << d.id << " error " << error << " stderr " << d.stderr_ticks;
  }
}

}  // namespace
}  // namespace uwb::calibration
