// The tracker's per-tag state is bounded: never more than max_tags held (the least recently
// updated forgotten, their open epochs still solved), tags idle longer than tag_idle forgotten,
// and a forgotten tag that returns gets fixes again. Real store on a temporary file; the idle
// clock is injected.
#include "server/live/position_tracker.h"

#include <atomic>
#include <functional>
#include <thread>

#include "gtest/gtest.h"
#include "tests/live/tag_exchanges.h"
#include "tests/storage/test_util.h"

namespace uwb::live {
namespace {

// Four anchors on a 2 m circle at one height: a tag at the centre ranges 2 m to each, which is
// what testing::Exchange measures at 2 m with default delays.
std::unique_ptr<storage::Store> OpenSite(const storage::testing::TempDir& dir) {
  storage::StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = storage::Store::Open(options);
  EXPECT_TRUE(store.ok()) << store.status();
  const double xy[4][2] = {{2, 0}, {0, 2}, {-2, 0}, {0, -2}};
  for (int k = 0; k < 4; ++k) {
    storage::Device anchor;
    anchor.id = absl::StrCat("A", k);
    anchor.role = storage::DeviceRole::kAnchor;
    anchor.position = storage::Position3{xy[k][0], xy[k][1], 0};
    EXPECT_TRUE((*store)->fleet().UpsertDevice(anchor).ok());
  }
  return std::move(*store);
}

// One epoch of `tag` at the centre: an exchange with every anchor, 1 ms apart on the tag's
// clock, from `time_ns` (also the samples' wall time).
std::vector<RangingSample> Epoch(const std::string& tag, int64_t time_ns) {
  std::vector<RangingSample> samples;
  for (int k = 0; k < 4; ++k) {
    const double t_s = static_cast<double>(time_ns) * 1e-9 + k * 1e-3;
    samples.push_back(testing::Exchange(tag, absl::StrCat("A", k), t_s, 2.0, {}, time_ns));
  }
  return samples;
}

// Polls the worker's stats until `done` (no timing asserted: the deadline only ends a hang).
bool WaitFor(const PositionTracker& tracker, const std::function<bool(const TrackerStats&)>& done) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < deadline) {
    if (done(tracker.stats())) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

TEST(PositionTrackerTest, HoldsAtMostMaxTagsAndAnEvictedTagGetsFixesAgain) {
  storage::testing::TempDir dir;
  auto store = OpenSite(dir);
  TrackerOptions options;
  options.max_tags = 10;
  PositionTracker tracker(*store, options);
  std::vector<RangingSample> all;
  for (int t = 0; t < 50; ++t) {
    for (RangingSample& s : Epoch(absl::StrCat("T", t), 1'000'000'000)) all.push_back(s);
  }
  tracker.Offer(all);
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.fixes == 50; }))
      << "fixes " << tracker.stats().fixes << " of 50";  // evicted epochs are solved, not lost
  TrackerStats stats = tracker.stats();
  EXPECT_LE(stats.tags, 10);
  EXPECT_GE(stats.tags_evicted, 40);
  EXPECT_EQ(stats.tags + stats.tags_evicted, 50);

  uint64_t cursor = 0;
  (void)tracker.WaitForFixes(&cursor, std::chrono::milliseconds(0));
  tracker.Offer(Epoch("T0", 2'000'000'000));  // T0 was among the first forgotten
  std::vector<storage::PositionFix> fixes;
  for (int k = 0; k < 100 && fixes.empty(); ++k) {
    fixes = tracker.WaitForFixes(&cursor, std::chrono::milliseconds(100));
  }
  ASSERT_EQ(fixes.size(), 1u);
  EXPECT_EQ(fixes[0].tag, "T0");
  EXPECT_EQ(fixes[0].time_ns, 2'000'000'000);
  EXPECT_EQ(fixes[0].anchors_used, 4);
  EXPECT_NEAR(fixes[0].x_m, 0, 0.01) << "expected the centre";
  EXPECT_NEAR(fixes[0].y_m, 0, 0.01) << "expected the centre";
  EXPECT_LE(tracker.stats().tags, 10);
}

TEST(PositionTrackerTest, ForgetsTagsIdleLongerThanTagIdle) {
  storage::testing::TempDir dir;
  auto store = OpenSite(dir);
  auto start = std::chrono::steady_clock::now();
  std::atomic<int64_t> elapsed_s{0};
  TrackerOptions options;
  options.tag_idle = std::chrono::minutes(1);
  options.now = [&] { return start + std::chrono::seconds(elapsed_s.load()); };
  PositionTracker tracker(*store, options);
  for (int t = 0; t < 4; ++t) tracker.Offer(Epoch(absl::StrCat("T", t), 1'000'000'000));
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.fixes == 4 && s.tags == 4; }));

  elapsed_s = 90;  // T0..T3 idle for 90 s; T9 arrives now
  tracker.Offer(Epoch("T9", 91'000'000'000));
  ASSERT_TRUE(WaitFor(
      tracker,
      [](const TrackerStats& s) { return s.fixes == 5 && s.tags_evicted == 4 && s.tags == 1; }))
      << "tags " << tracker.stats().tags << ", evicted " << tracker.stats().tags_evicted;

  tracker.Offer(Epoch("T0", 92'000'000'000));  // a forgotten tag is positioned again
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.fixes == 6 && s.tags == 2; }))
      << "fixes " << tracker.stats().fixes << ", tags " << tracker.stats().tags;
  EXPECT_EQ(tracker.stats().tags_evicted, 4);
}

}  // namespace
}  // namespace uwb::live
