// `best`: recovers the simulator's delays within its stated standard errors, resists NLOS
// outliers, and honours its options (loss, tuning).
#include <cmath>
#include <map>
#include <string>
#include <utility>
#include <vector>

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
  options.robust.model = RobustParams::Model::kMEstimator;
  options.robust.loss = RobustParams::Loss::kHuber;
  options.robust.tuning = 1.345;
  absl::StatusOr<CalibrationResult> huber = Calibrate(data, Method::kBest, options);
  ASSERT_TRUE(huber.ok()) << huber.status();
  CalibrationOptions cauchy_options;
  cauchy_options.robust.model = RobustParams::Model::kMEstimator;
  absl::StatusOr<CalibrationResult> cauchy = Calibrate(data, Method::kBest, cauchy_options);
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

sim::Simulation SiteWithNlos(uint64_t seed, double nlos, std::map<std::string, double> per_device) {
  sim::SiteParams site;
  site.anchors = 10;
  site.tags = 0;
  site.anchor_samples_min = 30;
  site.anchor_samples_max = 300;
  sim::RadioParams radio;
  radio.nlos_fraction = nlos;
  radio.device_nlos_fraction = std::move(per_device);
  return sim::SimulateSite(site, {}, radio, seed);
}

// Issue 10 item 8: one device's exchanges 50 % NLOS, the others' 2 %. The per-pair MAD scales of
// a symmetric fit took that device's NLOS for noise (12-58 ticks off, z 10-20).
TEST(RobustMethodTest, OneHeavilyNlosDeviceStaysWithinThreeTicksAndThreeStandardErrors) {
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const sim::Simulation sim = SiteWithNlos(seed, 0.02, {{"A3", 0.5}});
    const CalibrationDataset data = simfix::FeedDataset(
        sim, *Reference::Parse("surveyed", simfix::SurveyedPositions(sim.truth)));
    absl::StatusOr<CalibrationResult> r = Calibrate(data, Method::kBest);
    ASSERT_TRUE(r.ok()) << r.status();
    for (const DeviceDelay& d : r->devices) {
      const double e = d.delay_ticks - sim.truth.Find(d.id)->delay_ticks;
      SCOPED_TRACE(::testing::Message() << "seed " << seed << " device " << d.id);
      EXPECT_LE(std::abs(e), 3.0) << "error " << e << " ticks, expected |e| <= 3";
      EXPECT_LE(std::abs(e / d.stderr_ticks), 3.0)
          << "error " << e << " stderr " << d.stderr_ticks << ": |z| expected <= 3";
    }
  }
}

// Issue 10 item 9: z = error / stderr has a std of at most 1.3 at 0-20 % NLOS, per seed.
TEST(RobustMethodTest, StandardErrorsStayHonestUpToTwentyPercentNlos) {
  for (double nlos : {0.0, 0.1, 0.2}) {
    for (Method method : {Method::kBest, Method::kPaper}) {
      for (uint64_t seed = 1; seed <= 3; ++seed) {
        sim::SiteParams site;
        site.anchors = 20;
        site.tags = 0;
        site.anchor_samples_min = 30;
        site.anchor_samples_max = 300;
        sim::RadioParams radio;
        radio.nlos_fraction = nlos;
        const sim::Simulation s = sim::SimulateSite(site, {}, radio, seed);
        const CalibrationDataset data = simfix::FeedDataset(
            s, *Reference::Parse("surveyed", simfix::SurveyedPositions(s.truth)));
        absl::StatusOr<CalibrationResult> r = Calibrate(data, method);
        ASSERT_TRUE(r.ok()) << r.status();
        std::vector<double> z;
        for (const DeviceDelay& d : r->devices) {
          z.push_back((d.delay_ticks - s.truth.Find(d.id)->delay_ticks) / d.stderr_ticks);
        }
        double mean = 0, var = 0;
        for (double v : z) mean += v / static_cast<double>(z.size());
        for (double v : z) var += (v - mean) * (v - mean) / static_cast<double>(z.size() - 1);
        EXPECT_LE(std::sqrt(var), 1.3) << MethodName(method) << " NLOS " << nlos << " seed " << seed
                                       << ": std of z " << std::sqrt(var);
      }
    }
  }
}

}  // namespace
}  // namespace uwb::calibration
