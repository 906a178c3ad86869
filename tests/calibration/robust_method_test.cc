// `best`: recovers the simulator's delays within its stated standard errors, resists NLOS
// outliers, and honours its options (loss, tuning).
#include <cmath>

#include "gtest/gtest.h"
#include "server/core/calibration/calibration.h"
#include "tests/calibration/sim_fixture.h"

namespace uwb::calibration {
namespace {

TEST(RobustMethodTest, StandardErrorsMatchTheActualErrorsInLineOfSight) {
  // Pool z = (estimate - truth) / stderr over devices and seeds; a calibrated standard error
  // gives an RMS z near 1.
  double z2 = 0;
  int n = 0;
  for (uint64_t seed = 1; seed <= 6; ++seed) {
    sim::SiteParams site;
    site.anchors = 10;
    site.tags = 0;
    site.anchor_samples_min = 30;
    site.anchor_samples_max = 300;
    const sim::Simulation sim = sim::SimulateSite(site, {}, {}, seed);
    const CalibrationDataset data = simfix::FeedDataset(
        sim, *Reference::Parse("surveyed", simfix::SurveyedPositions(sim.truth)));
    absl::StatusOr<CalibrationResult> r = Calibrate(data, Method::kBest);
    ASSERT_TRUE(r.ok()) << r.status();
    for (const DeviceDelay& d : r->devices) {
      ASSERT_GT(d.stderr_ticks, 0);
      const double z = (d.delay_ticks - sim.truth.Find(d.id)->delay_ticks) / d.stderr_ticks;
      z2 += z * z;
      ++n;
    }
  }
  const double rms_z = std::sqrt(z2 / n);
  EXPECT_GT(rms_z, 0.6) << "standard errors too large: RMS z = " << rms_z;
  EXPECT_LT(rms_z, 1.6) << "standard errors too small: RMS z = " << rms_z;
}

TEST(RobustMethodTest, HeavyNlosBarelyMovesTheDelays) {
  // A jig with 25 % NLOS exchanges (0.1-1 m excess): a plain mean would be biased by ~14 cm of
  // range (~30 ticks per pair sum); the robust fit stays within ~1 tick.
  sim::RadioParams radio;
  radio.nlos_fraction = 0.25;
  for (uint64_t seed : {1, 2}) {
    const sim::Simulation sim = sim::SimulateJig({}, {}, radio, seed);
    const CalibrationDataset data = simfix::FeedDataset(sim, *Reference::Parse("jig:2"));
    absl::StatusOr<CalibrationResult> best = Calibrate(data, Method::kBest);
    ASSERT_TRUE(best.ok()) << best.status();
    const double rms = simfix::DelayRmsTicks(*best, sim.truth);
    EXPECT_LT(rms, 1.5) << "seed " << seed << ": best delay RMS " << rms << " ticks";
  }
}

TEST(RobustMethodTest, HuberAndCauchyBothWork) {
  const sim::Simulation sim = simfix::AcceptanceSite(11);
  const CalibrationDataset data =
      simfix::FeedDataset(sim, *Reference::Parse("surveyed", simfix::SurveyedPositions(sim.truth)));
  CalibrationOptions options;
  options.robust.loss = RobustParams::Loss::kHuber;
  options.robust.tuning = 1.345;
  absl::StatusOr<CalibrationResult> huber = Calibrate(data, Method::kBest, options);
  ASSERT_TRUE(huber.ok()) << huber.status();
  absl::StatusOr<CalibrationResult> cauchy = Calibrate(data, Method::kBest);
  ASSERT_TRUE(cauchy.ok()) << cauchy.status();
  const double rms_huber = simfix::DelayRmsTicks(*huber, sim.truth);
  const double rms_cauchy = simfix::DelayRmsTicks(*cauchy, sim.truth);
  EXPECT_LT(rms_huber, 1.5) << rms_huber;
  EXPECT_LT(rms_cauchy, 1.0) << rms_cauchy;
  // Huber's bounded (not redescending) influence lets one-sided NLOS pull it further.
  EXPECT_LT(rms_cauchy, rms_huber) << "cauchy " << rms_cauchy << " huber " << rms_huber;
  options.robust.tuning = -1;
  EXPECT_EQ(Calibrate(data, Method::kBest, options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace uwb::calibration
