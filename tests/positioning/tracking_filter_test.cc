#include "server/core/positioning/tracking_filter.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "gtest/gtest.h"
#include "tests/positioning/tracking_run.h"

namespace uwb::positioning {
namespace {

constexpr double kSigmaM = 0.023;
constexpr int64_t kEpochNs = 100'000'000;  // 10 Hz

const std::vector<Eigen::Vector3d>& TrackAnchors() {
  static const std::vector<Eigen::Vector3d> a = {{0, 0, 0},  {20, 0, 0},  {20, 15, 0},
                                                 {0, 15, 0}, {10, -1, 0}, {10, 16, 0}};
  return a;
}

FixOptions Plane() {
  FixOptions o;
  o.dimensions = Dimensions::k2D;
  o.range_sigma_m = kSigmaM;
  return o;
}

std::vector<AnchorRange> RangesAt(const Eigen::Vector3d& p, std::mt19937& rng,
                                  double nlos_excess_on_first = 0) {
  std::normal_distribution<double> noise(0, kSigmaM);
  std::vector<AnchorRange> out;
  for (size_t k = 0; k < TrackAnchors().size(); ++k) {
    out.push_back(
        {"A" + std::to_string(k), TrackAnchors()[k],
         (p - TrackAnchors()[k]).norm() + noise(rng) + (k == 0 ? nlos_excess_on_first : 0)});
  }
  return out;
}

// The epoch's checked fix, as the tracker makes it.
CheckedFix RawFix(const std::vector<AnchorRange>& ranges, const FixOptions& mode = Plane()) {
  CheckOptions check;
  check.range_sigma_m = kSigmaM;
  Site site;
  site.min_m = {-1, -2, 0};
  site.max_m = {21, 17, 0};
  absl::StatusOr<CheckedFix> fix = SolveCheckedFix(ranges, site, mode, check);
  EXPECT_TRUE(fix.ok()) << fix.status();
  return *fix;
}

// `epochs` epochs of a tag standing at `at`, from time 0: the track converges there.
void StandStill(TrackingFilter& filter, const Eigen::Vector3d& at, std::mt19937& rng, int epochs) {
  for (int k = 0; k < epochs; ++k) {
    const std::vector<AnchorRange> ranges = RangesAt(at, rng);
    const CheckedFix raw = RawFix(ranges);
    ASSERT_TRUE(filter.Update(k * kEpochNs, ranges, Plane(), &raw));
  }
}

TEST(TrackingFilterTest, NothingBeforeAFixStartsTheTrack) {
  TrackingFilter filter;
  std::mt19937 rng(1);
  EXPECT_FALSE(filter.Update(0, RangesAt({5, 5, 0}, rng), Plane(), nullptr));
  EXPECT_FALSE(filter.started());
  const std::vector<AnchorRange> ranges = RangesAt({5, 5, 0}, rng);
  const CheckedFix raw = RawFix(ranges);
  std::optional<TrackedFix> first = filter.Update(kEpochNs, ranges, Plane(), &raw);
  ASSERT_TRUE(first);
  EXPECT_TRUE(first->restarted);
  EXPECT_NEAR((first->position_m - raw.fix.position_m).norm(), 0, 1e-9) << "starts at the fix";
}

// A tag walking a straight line at 1 m/s: the filtered track is closer to the truth than the
// raw fixes, its velocity is the walk's, and its reported sigma matches its actual error.
TEST(TrackingFilterTest, ConstantVelocityWalkIsSmootherThanTheRawFixes) {
  TrackingOptions options;
  options.range_sigma_m = kSigmaM;
  TrackingFilter filter(options);
  std::mt19937 rng(7);
  const Eigen::Vector3d v(0.8, 0.6, 0);
  double raw2 = 0, filtered2 = 0, sigma2 = 0;
  int n = 0;
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3d truth = Eigen::Vector3d(3, 3, 0) + v * (0.1 * k);
    const std::vector<AnchorRange> ranges = RangesAt(truth, rng);
    const CheckedFix raw = RawFix(ranges);
    std::optional<TrackedFix> t = filter.Update(k * kEpochNs, ranges, Plane(), &raw);
    ASSERT_TRUE(t);
    if (k < 30) continue;  // converged
    raw2 += (raw.fix.position_m - truth).head<2>().squaredNorm();
    filtered2 += (t->position_m - truth).head<2>().squaredNorm();
    sigma2 += t->horizontal_sigma_m * t->horizontal_sigma_m;
    ++n;
    EXPECT_FALSE(t->refused) << k;
  }
  const double raw_rmse = std::sqrt(raw2 / n), filtered_rmse = std::sqrt(filtered2 / n);
  EXPECT_LT(filtered_rmse, 0.9 * raw_rmse) << raw_rmse;
  EXPECT_NEAR(std::sqrt(sigma2 / n) / filtered_rmse, 1.0, 0.35) << "honest covariance";
}

TEST(TrackingFilterTest, AnNlosRangeFailsTheGateAndDoesNotMoveTheTrack) {
  TrackingOptions options;
  options.range_sigma_m = kSigmaM;
  TrackingFilter filter(options);
  std::mt19937 rng(3);
  const Eigen::Vector3d at(8, 6, 0);
  StandStill(filter, at, rng, 30);
  // An epoch without a checked fix (none was good): the gate alone finds the blocked range.
  const std::vector<AnchorRange> blocked = RangesAt(at, rng, /*nlos_excess_on_first=*/0.5);
  std::optional<TrackedFix> t = filter.Update(30 * kEpochNs, blocked, Plane(), nullptr);
  ASSERT_TRUE(t);
  ASSERT_EQ(t->gated_anchors, std::vector<std::string>{"A0"});
  EXPECT_EQ(t->ranges_used, 5);
  EXPECT_FALSE(t->refused);
  EXPECT_FALSE(t->manoeuvre);
  EXPECT_LT((t->position_m - at).head<2>().norm(), 0.03);
  absl::StatusOr<Fix> plain = SolveFix(blocked, Plane());
  ASSERT_TRUE(plain.ok());
  EXPECT_GT((plain->position_m - at).head<2>().norm(), 0.05) << "a plain fix is dragged";
  // With the checked fix, which excluded it too.
  const std::vector<AnchorRange> again = RangesAt(at, rng, 0.5);
  const CheckedFix checked = RawFix(again);
  ASSERT_EQ(checked.excluded_anchors, std::vector<std::string>{"A0"});
  t = filter.Update(31 * kEpochNs, again, Plane(), &checked);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->gated_anchors, std::vector<std::string>{"A0"});
  EXPECT_LT((t->position_m - at).head<2>().norm(), 0.03);
}

// A tag that truly moved (a jump no turn explains, e.g. carried through a wall, or a fix with
// NLOS the checks missed): its epochs are refused (the prediction is served) for
// restart_after_refused epochs, then the track restarts at the checked fix; a long gap
// restarts at once.
TEST(TrackingFilterTest, AJumpIsRefusedThenTheTrackRestartsThereAndAfterAGap) {
  TrackingOptions options;
  options.range_sigma_m = kSigmaM;
  TrackingFilter filter(options);
  std::mt19937 rng(5);
  int64_t t = 0;
  auto epoch = [&](const Eigen::Vector3d& at) {
    const std::vector<AnchorRange> ranges = RangesAt(at, rng);
    const CheckedFix raw = RawFix(ranges);
    t += kEpochNs;
    return filter.Update(t, ranges, Plane(), &raw);
  };
  for (int k = 0; k < 20; ++k) ASSERT_TRUE(epoch({4, 4, 0}));
  const Eigen::Vector3d moved(14, 10, 0);
  std::optional<TrackedFix> last;
  for (int k = 0; k < options.restart_after_refused; ++k) {
    last = epoch(moved);
    ASSERT_TRUE(last);
    EXPECT_TRUE(last->refused) << k;
    EXPECT_FALSE(last->manoeuvre) << "no turn reaches it";
    EXPECT_LT((last->position_m - Eigen::Vector3d(4, 4, 0)).head<2>().norm(), 0.2);
  }
  last = epoch(moved);
  ASSERT_TRUE(last);
  EXPECT_TRUE(last->restarted);
  EXPECT_LT((last->position_m - moved).head<2>().norm(), 0.1);
  // Two and a half seconds without an epoch, then somewhere else: restarted there.
  t += 25 * kEpochNs;
  last = epoch({6, 12, 0});
  ASSERT_TRUE(last);
  EXPECT_TRUE(last->restarted);
  EXPECT_LT((last->position_m - Eigen::Vector3d(6, 12, 0)).head<2>().norm(), 0.1);
}

// A tag walking at 1 m/s that turns back: the turn is a manoeuvre, followed within an epoch or
// two instead of being gated away.
TEST(TrackingFilterTest, ATurnIsFollowed) {
  TrackingOptions options;
  options.range_sigma_m = kSigmaM;
  TrackingFilter filter(options);
  std::mt19937 rng(9);
  Eigen::Vector3d at(5, 7, 0);
  const Eigen::Vector3d v(1, 0, 0);
  int manoeuvres = 0;
  for (int k = 0; k < 80; ++k) {
    at += (k < 40 ? v : -v) * 0.1;  // back the way it came after 4 s
    const std::vector<AnchorRange> ranges = RangesAt(at, rng);
    const CheckedFix raw = RawFix(ranges);
    std::optional<TrackedFix> t = filter.Update(k * kEpochNs, ranges, Plane(), &raw);
    ASSERT_TRUE(t);
    manoeuvres += t->manoeuvre ? 1 : 0;
    EXPECT_FALSE(t->restarted && k > 0) << k;
    if (k >= 43) {
      EXPECT_LT((t->position_m - at).head<2>().norm(), 0.06) << k;
    }
  }
  EXPECT_GE(manoeuvres, 1);
}

// On the simulator, tags walking random waypoints (a turn at each, at any moment between
// epochs): at 2 m/s with 10 % NLOS the track is nearer the truth than the raw fixes on every
// seed, and running at 5 m/s in line of sight it is about as near on average (0.93 of the raw
// RMSE on these seeds; the filter before this test took 1.43: each turn was gated as NLOS and
// its epochs refused until the track restarted). tracking_eval prints the whole table.
TEST(TrackingFilterTest, TurnsAtRandomWaypointsAreFollowed) {
  TrackingOptions options;
  options.range_sigma_m = kTrackingRangeSigmaM;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const TrackingRun walk = RunTracking(false, 2.0, 0.1, 30, seed, options);
    EXPECT_LT(walk.filtered.Rmse(), walk.raw.Rmse()) << "seed " << seed;
  }
  double ratio_sum = 0;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const TrackingRun run = RunTracking(false, 5.0, 0.0, 30, seed, options);
    ratio_sum += run.filtered.Rmse() / run.raw.Rmse();
  }
  EXPECT_LT(ratio_sum / 5, 1.1);
}

// A tag running at 5 m/s turns back while its epochs' fixes are not good (ambiguous, as fast
// epochs often are): most ranges then refuse the prediction, and the not-good fix sizes the turn
// that lets them place the tag. Before, each such epoch was refused and the prediction ran away
// at twice the speed until a good fix came (here 0.5 m more per epoch).
TEST(TrackingFilterTest, AReversalAtSpeedIsFollowedWhenTheFixesAreNotGood) {
  TrackingOptions options;
  options.range_sigma_m = kSigmaM;
  TrackingFilter filter(options);
  std::mt19937 rng(23);
  Eigen::Vector3d at(3, 7, 0);
  const Eigen::Vector3d v(5, 0, 0);
  for (int k = 0; k < 40; ++k) {
    at += (k < 28 ? v : -v) * 0.1;  // back the way it came after 2.8 s, 17 m along
    const std::vector<AnchorRange> ranges = RangesAt(at, rng);
    CheckedFix raw = RawFix(ranges);
    if (k >= 28 && k < 34) raw.quality = FixQuality::kSuspect;
    std::optional<TrackedFix> t = filter.Update(k * kEpochNs, ranges, Plane(), &raw);
    ASSERT_TRUE(t);
    if (k < 28) continue;
    EXPECT_FALSE(t->restarted) << k << ": only a good fix restarts the track";
    if (k >= 30) {
      EXPECT_LT((t->position_m - at).head<2>().norm(), 0.1) << k;
    }
    if (k >= 31) {
      EXPECT_LT((t->velocity_mps + v).head<2>().norm(), 1.0) << k;
    }
  }
}

// In 3D at running speed with 10 % NLOS the track is nearer the truth than the raw fixes (it was
// 3.06 times farther on seed 1: a missed reversal, then only ambiguous fixes).
TEST(TrackingFilterTest, ThreeDimensionalRunWithNlosBeatsTheRawFixes) {
  TrackingOptions options;
  options.range_sigma_m = kTrackingRangeSigmaM;
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    const TrackingRun run = RunTracking(true, 5.0, 0.1, 30, seed, options);
    EXPECT_LT(run.filtered.Rmse(), run.raw.Rmse()) << "seed " << seed;
  }
}

// With several ranges blocked the checked fix can leave out a good range and keep a blocked
// one. A track that knows the position better than one range does tells them apart: the
// blocked range is refused, the good one used.
TEST(TrackingFilterTest, ATightTrackOverrulesAFixThatExcludedAGoodRange) {
  TrackingOptions options;
  options.range_sigma_m = kSigmaM;
  TrackingFilter filter(options);
  std::mt19937 rng(17);
  const Eigen::Vector3d at(9, 5, 0);
  StandStill(filter, at, rng, 30);
  const std::vector<AnchorRange> blocked = RangesAt(at, rng, /*nlos_excess_on_first=*/0.4);
  CheckedFix wrong = RawFix(RangesAt(at, rng));
  wrong.excluded_anchors = {"A1"};  // a good range; A0, blocked, kept
  std::optional<TrackedFix> t = filter.Update(30 * kEpochNs, blocked, Plane(), &wrong);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->gated_anchors, std::vector<std::string>{"A0"});
  EXPECT_EQ(t->ranges_used, 5);
  EXPECT_FALSE(t->refused);
  EXPECT_LT((t->position_m - at).head<2>().norm(), 0.03);
}

TEST(TrackingFilterTest, TwoDimensionalTrackStaysAtTheTagHeight) {
  TrackingFilter filter;
  std::mt19937 rng(11);
  FixOptions plane = Plane();
  plane.tag_height_m = 1.2;
  plane.tag_height_sigma_m = 0.05;
  std::optional<TrackedFix> t;
  for (int k = 0; k < 20; ++k) {
    std::vector<AnchorRange> ranges = RangesAt({5, 7, 1.2}, rng);
    const CheckedFix raw = RawFix(ranges, plane);
    t = filter.Update(k * kEpochNs, ranges, plane, &raw);
    ASSERT_TRUE(t);
  }
  EXPECT_NEAR(t->position_m.z(), 1.2, 0.02);
  EXPECT_DOUBLE_EQ(t->vertical_sigma_m, 0.05) << "the height's own uncertainty, as raw fixes";
}

}  // namespace
}  // namespace uwb::positioning
