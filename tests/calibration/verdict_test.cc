// The quality verdict: a good calibration is good; jig:2 on site data (distances 1-25 m all
// claimed 2 m) is bad, naming implausible delays and inconsistent pairs.
#include "server/core/calibration/verdict.h"

#include "gtest/gtest.h"
#include "server/core/calibration/calibration.h"
#include "tests/calibration/sim_fixture.h"

namespace uwb::calibration {
namespace {

TEST(VerdictTest, SurveyedSiteIsGoodAndJigReferenceOnSiteDataIsBad) {
  for (uint64_t seed : {1, 2, 3}) {
    const sim::Simulation sim = simfix::AcceptanceSite(seed);
    const CalibrationDataset surveyed = simfix::FeedDataset(
        sim, *Reference::Parse("surveyed", simfix::SurveyedPositions(sim.truth)));
    for (Method m : {Method::kBest, Method::kPaper}) {
      absl::StatusOr<CalibrationResult> r = Calibrate(surveyed, m);
      ASSERT_TRUE(r.ok()) << r.status();
      std::string reasons;
      for (const std::string& s : r->verdict.reasons) reasons += s + "\n";
      EXPECT_EQ(r->verdict.level, VerdictLevel::kGood) << MethodName(m) << " seed " << seed << ":\n"
                                                       << reasons;
    }
    const CalibrationDataset jig = simfix::FeedDataset(sim, *Reference::Parse("jig:2"));
    absl::StatusOr<CalibrationResult> wrong = Calibrate(jig, Method::kBest);
    ASSERT_TRUE(wrong.ok()) << wrong.status();
    EXPECT_EQ(wrong->verdict.level, VerdictLevel::kBad);
    std::string all;
    for (const std::string& s : wrong->verdict.reasons) all += s + "\n";
    EXPECT_NE(all.find("from the nominal 32872"), std::string::npos) << all;
    EXPECT_NE(all.find("disagrees with the other pairs"), std::string::npos) << all;
  }
}

TEST(VerdictTest, NoneIsBadAndNoisyPairsAreSuspect) {
  const sim::Simulation sim = sim::SimulateJig({}, {}, {}, 1);
  const CalibrationDataset data = simfix::FeedDataset(sim, *Reference::Parse("jig:2"));
  absl::StatusOr<CalibrationResult> none = Calibrate(data, Method::kNone);
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(none->verdict.level, VerdictLevel::kBad);
  absl::StatusOr<CalibrationResult> best = Calibrate(data, Method::kBest);
  ASSERT_TRUE(best.ok());
  EXPECT_EQ(best->verdict.level, VerdictLevel::kGood);
  CalibrationResult noisy = *best;
  noisy.pairs[0].robust_std_after_m = 0.4;
  const Verdict v = AssessCalibration(noisy);
  EXPECT_EQ(v.level, VerdictLevel::kSuspect);
  ASSERT_EQ(v.reasons.size(), 1u);
  EXPECT_NE(v.reasons[0].find("residual spread 0.400 m"), std::string::npos) << v.reasons[0];
}

}  // namespace
}  // namespace uwb::calibration
