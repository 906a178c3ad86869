// Position history: appends, a tag's track in a time range, latest per tag.
#include "storage/positions.h"

#include <cmath>
#include <cstdint>
#include <optional>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::TempDir;

PositionFix Fix(const std::string& tag, int64_t t, double x) {
  return {
      tag,           t,    x,    2 * x,       1.0, 5, 0.03, 1.2, std::nullopt, "good", {"A1", "A7"},
      "A1 excluded", 0.02, 0.05, std::nullopt};
}

TEST(StoragePositionsTest, TrackLatestAndLatestAll) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  PositionStore& positions = (*store)->positions();
  std::vector<PositionFix> fixes;
  for (int k = 0; k < 10; ++k) {
    fixes.push_back(Fix("T0", 1000 + k * 100, k));
    fixes.push_back(Fix("T1", 1050 + k * 100, -k));
  }
  fixes[3].calibration_id = 7;
  ASSERT_TRUE(positions.Append(fixes).ok());

  auto track = positions.Track("T0", 1200, 1500);
  ASSERT_TRUE(track.ok()) << track.status();
  ASSERT_EQ(track->size(), 3u);
  EXPECT_EQ((*track)[0], fixes[4]);
  EXPECT_EQ((*track)[2].time_ns, 1400);
  EXPECT_EQ(positions.Track("T0", 0, 1'000'000, 4)->size(), 4u);
  EXPECT_EQ(positions.Track("T1")->at(1), fixes[3]);
  EXPECT_TRUE(positions.Track("nobody")->empty());

  auto latest = positions.Latest("T1");
  ASSERT_TRUE(latest.ok());
  EXPECT_EQ(*latest, fixes[19]);
  EXPECT_EQ(positions.Latest("nobody").status().code(), absl::StatusCode::kNotFound);

  auto all = positions.LatestAll();
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), 2u);
  EXPECT_EQ((*all)[0], fixes[18]);
  EXPECT_EQ((*all)[1], fixes[19]);
}

// Pages of a track: every fix once, in order, however the pages fall; fixes sharing a time are
// not split or repeated at a page's edge; the window still holds.
TEST(StoragePositionsTest, TrackPagesCoverTheWindowOnceEvenAcrossFixesOfOneTime) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  PositionStore& positions = (*store)->positions();
  std::vector<PositionFix> fixes;
  for (int k = 0; k < 23; ++k) fixes.push_back(Fix("T0", 1000 + (k / 3) * 100, k));  // 3 a time
  fixes.push_back(Fix("T1", 1000, 99));
  ASSERT_TRUE(positions.Append(fixes).ok());
  for (const int64_t limit : {1, 2, 3, 4, 7, 23, 50}) {
    SCOPED_TRACE(limit);
    std::vector<PositionFix> read;
    std::optional<TrackCursor> after;
    int pages = 0;
    do {
      auto page = positions.ReadTrackPage("T0", INT64_MIN, INT64_MAX, limit, after);
      ASSERT_TRUE(page.ok()) << page.status();
      ASSERT_LE(static_cast<int64_t>(page->fixes.size()), limit);
      read.insert(read.end(), page->fixes.begin(), page->fixes.end());
      after = page->next;
      ASSERT_LT(++pages, 100);
    } while (after);
    EXPECT_EQ(pages, (23 + limit - 1) / limit) << "no empty page at the end";
    ASSERT_EQ(read.size(), 23u);
    for (size_t k = 0; k < read.size(); ++k) EXPECT_EQ(read[k], fixes[k]) << k;
  }
  // The window: times 1100..1299 hold fixes 3..8.
  auto first = positions.ReadTrackPage("T0", 1100, 1300, 4, std::nullopt);
  ASSERT_TRUE(first.ok());
  ASSERT_EQ(first->fixes.size(), 4u);
  EXPECT_EQ(first->fixes[0], fixes[3]);
  ASSERT_TRUE(first->next.has_value());
  auto second = positions.ReadTrackPage("T0", 1100, 1300, 4, first->next);
  ASSERT_TRUE(second.ok());
  ASSERT_EQ(second->fixes.size(), 2u);
  EXPECT_EQ(second->fixes[1], fixes[8]);
  EXPECT_FALSE(second->next.has_value());
  EXPECT_EQ(positions.ReadTrackPage("T0", 0, 10, 0, std::nullopt).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(positions.ReadTrackPage("nobody", 0, 10, 5, std::nullopt)->fixes.empty());
}

TEST(StoragePositionsTest, UnknownQualityRoundTripsAsNanAndBadFixesAreRefused) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  PositionFix fix = Fix("T0", 5, 1);
  fix.dop = std::nan("");
  ASSERT_TRUE((*store)->positions().Append({fix}).ok());
  EXPECT_TRUE(std::isnan((*store)->positions().Latest("T0")->dop));

  PositionFix bad = Fix("T0", 6, 1);
  bad.x_m = INFINITY;
  absl::Status status = (*store)->positions().Append({Fix("T0", 7, 1), bad});
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), ::testing::HasSubstr("position 1 (tag 'T0'): x_m"));
  EXPECT_EQ((*store)->positions().Track("T0")->size(), 1u) << "a refused append stores nothing";
}

TEST(StoragePositionsTest, TheTrackingFiltersEstimateRoundTripsBesideItsFix) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  std::vector<PositionFix> fixes = {Fix("T0", 100, 1), Fix("T0", 200, 2), Fix("T0", 300, 3)};
  fixes[1].tracked = TrackedPosition{1.9,
                                     3.8,
                                     1.0,
                                     0.5,
                                     -0.25,
                                     0,
                                     0.012,
                                     0.04,
                                     6,
                                     {"A2", "A5"},
                                     TrackedPosition::State::kRestarted};
  fixes[2].tracked = TrackedPosition{
      2.95, 5.9, 1.0, 0.5, -0.2, 0.01, 0.011, 0.04, 0, {}, TrackedPosition::State::kPredicted};
  ASSERT_TRUE((*store)->positions().Append(fixes).ok());
  auto track = (*store)->positions().Track("T0");
  ASSERT_TRUE(track.ok()) << track.status();
  EXPECT_EQ(*track, fixes);  // the first without one reads back without one
  EXPECT_EQ(*(*store)->positions().Latest("T0"), fixes[2]);

  PositionFix bad = Fix("T0", 400, 4);
  bad.tracked = TrackedPosition{};
  bad.tracked->vertical_sigma_m = -1;
  absl::Status status = (*store)->positions().Append({bad});
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), ::testing::HasSubstr("tracked.vertical_sigma_m = -1"));
  bad.tracked->vertical_sigma_m = 0;
  bad.tracked->vx_mps = NAN;
  EXPECT_THAT((*store)->positions().Append({bad}).message(),
              ::testing::HasSubstr("tracked.vx_mps = nan is not accepted; expected a finite"));
  EXPECT_EQ((*store)->positions().Track("T0")->size(), 3u);
}

}  // namespace
}  // namespace uwb::storage
