// An epoch's ranges into the fix the API shows, without the tracker's threads: exact geometry,
// the fleet's anchors and delays, the tag's height, and the track between epochs.
#include "server/core/positioning/epoch_fix.h"

#include <cmath>

#include "gtest/gtest.h"

namespace uwb::positioning {
namespace {

// A 20 x 15 m hall with six anchors at one height: fixes are 2D at the tag's height.
FleetGeometry Hall(double z) {
  FleetGeometry fleet;
  const std::vector<Eigen::Vector3d> at = {{0, 0, z},   {10, 0, z},  {20, 0, z},
                                           {20, 15, z}, {10, 15, z}, {0, 15, z}};
  std::vector<Eigen::Vector3d> anchors;
  for (size_t k = 0; k < at.size(); ++k) {
    fleet.anchors["A" + std::to_string(k)] = at[k];
    fleet.calibrated_delay_ticks["A" + std::to_string(k)] = 32900;
    anchors.push_back(at[k]);
  }
  fleet.site = MakeSite(anchors);
  fleet.calibration_id = 7;
  return fleet;
}

std::vector<std::pair<std::string, double>> RangesFrom(const FleetGeometry& fleet,
                                                       const Eigen::Vector3d& tag,
                                                       double offset_m = 0) {
  std::vector<std::pair<std::string, double>> out;
  for (const auto& [id, p] : fleet.anchors) out.push_back({id, (tag - p).norm() + offset_m});
  return out;
}

TEST(EpochFixTest, ExactRangesGiveTheTagsPositionWithTheFleetsCalibration) {
  FleetGeometry fleet = Hall(2.5);
  fleet.calibrated_delay_ticks["T0"] = 32880;  // the tag is calibrated: no offset to solve
  EpochFixOptions options;
  options.default_height = {1.0, 0, false};
  const Eigen::Vector3d tag(7, 6, 1.0);
  const EpochFix out =
      SolveEpoch("T0", 1'000'000'123, RangesFrom(fleet, tag), fleet, options, nullptr);
  ASSERT_TRUE(out.fix.has_value());
  const PositionFix& f = *out.fix;
  EXPECT_EQ(f.tag, "T0");
  EXPECT_EQ(f.time_ns, 1'000'000'123);
  EXPECT_NEAR(f.x_m, 7, 1e-6);
  EXPECT_NEAR(f.y_m, 6, 1e-6);
  EXPECT_NEAR(f.z_m, 1.0, 1e-9);  // 2D at the site's default height
  EXPECT_EQ(f.anchors_used, 6);
  EXPECT_EQ(f.calibration_id, std::optional<int64_t>(7));
  EXPECT_EQ(f.quality, "good");
  EXPECT_FALSE(out.flagged);
  EXPECT_FALSE(f.tracked.has_value());
}

TEST(EpochFixTest, AnUncalibratedTagsCommonOffsetIsSolvedWithAnAnchorToSpare) {
  const FleetGeometry fleet = Hall(2.5);  // no delay for T1: DecaWave's default
  EpochFixOptions options;
  options.default_height = {1.0, 0, false};
  const Eigen::Vector3d tag(12, 4, 1.0);
  const EpochFix out =
      SolveEpoch("T1", 0, RangesFrom(fleet, tag, /*offset_m=*/0.35), fleet, options, nullptr);
  ASSERT_TRUE(out.fix.has_value());
  EXPECT_NEAR(out.fix->x_m, 12, 1e-4);
  EXPECT_NEAR(out.fix->y_m, 4, 1e-4);
}

TEST(EpochFixTest, RangesOfUnknownAnchorsAreLeftOutAndTooFewGiveNoFix) {
  const FleetGeometry fleet = Hall(2.5);
  EpochFixOptions options;
  options.default_height = {1.0, 0, false};
  const Eigen::Vector3d tag(7, 6, 1.0);
  std::vector<std::pair<std::string, double>> ranges = RangesFrom(fleet, tag);
  ranges.push_back({"DELETED", 3.0});  // an anchor removed from the registry since the range
  EpochFix out = SolveEpoch("T0", 0, ranges, fleet, options, nullptr);
  ASSERT_TRUE(out.fix.has_value());
  EXPECT_EQ(out.fix->anchors_used, 6);
  out = SolveEpoch("T0", 0, {{"A0", 5.0}, {"DELETED", 3.0}}, fleet, options, nullptr);
  EXPECT_FALSE(out.fix.has_value());
}

TEST(EpochFixTest, ATagsOwnHeightOverridesTheSites) {
  FleetGeometry fleet = Hall(2.5);
  fleet.tag_heights["T0"] = {0.4, 0, true};
  EpochFixOptions options;
  options.default_height = {1.0, 0, false};
  const Eigen::Vector3d tag(7, 6, 0.4);
  const EpochFix out = SolveEpoch("T0", 0, RangesFrom(fleet, tag), fleet, options, nullptr);
  ASSERT_TRUE(out.fix.has_value());
  EXPECT_NEAR(out.fix->z_m, 0.4, 1e-9);
  EXPECT_NEAR(out.fix->x_m, 7, 1e-4);
}

TEST(EpochFixTest, AnNlosRangeIsExcludedFlaggedOrNotButCounted) {
  FleetGeometry fleet = Hall(2.5);
  fleet.calibrated_delay_ticks["T0"] = 32880;
  EpochFixOptions options;
  options.default_height = {1.0, 0, false};
  std::vector<std::pair<std::string, double>> ranges = RangesFrom(fleet, {7, 6, 1.0});
  ranges[2].second += 0.8;  // excess path to A2
  const EpochFix out = SolveEpoch("T0", 0, ranges, fleet, options, nullptr);
  ASSERT_TRUE(out.fix.has_value());
  EXPECT_EQ(out.fix->excluded_anchors, std::vector<std::string>{"A2"});
  EXPECT_EQ(out.anchors_excluded, 1);
  EXPECT_NEAR(out.fix->x_m, 7, 0.01);
}

TEST(EpochFixTest, ATrackCarriesTheFilterAcrossEpochs) {
  FleetGeometry fleet = Hall(2.5);
  fleet.calibrated_delay_ticks["T0"] = 32880;
  EpochFixOptions options;
  options.default_height = {1.0, 0, false};
  TagTrack track;
  std::optional<TrackedPosition> last;
  for (int k = 0; k < 20; ++k) {  // 1 m/s along x, 10 Hz
    const Eigen::Vector3d tag(5 + 0.1 * k, 6, 1.0);
    const EpochFix out =
        SolveEpoch("T0", int64_t{100'000'000} * k, RangesFrom(fleet, tag), fleet, options, &track);
    ASSERT_TRUE(out.fix.has_value()) << k;
    ASSERT_TRUE(out.fix->tracked.has_value()) << k;
    last = out.fix->tracked;
  }
  ASSERT_NE(track.filter, nullptr);
  EXPECT_NEAR(last->x_m, 5 + 0.1 * 19, 0.02);
  EXPECT_NEAR(last->vx_mps, 1.0, 0.1);
  EXPECT_EQ(last->state, TrackedPosition::State::kUpdated);
}

}  // namespace
}  // namespace uwb::positioning
