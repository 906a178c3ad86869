// The tracker's per-tag state is bounded: never more than max_tags held (the least recently
// updated forgotten, their open epochs still solved), tags idle longer than tag_idle forgotten,
// and a forgotten tag that returns gets fixes again. Real store on a temporary file; the idle
// clock is injected.
#include "server/live/position_tracker.h"

#include <algorithm>
#include <atomic>
#include <functional>
#include <limits>
#include <map>
#include <thread>

#include "gtest/gtest.h"
#include "tests/live/tag_exchanges.h"
#include "tests/storage/test_util.h"

namespace uwb::live {
namespace {

// Four anchors on a 2 m circle at one height: a tag at the centre ranges 2 m to each, which is
// what test::Exchange measures at 2 m with default delays.
std::unique_ptr<storage::Store> OpenSite(const storage::test::TempDir& dir) {
  storage::StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = storage::Store::Open(options);
  EXPECT_TRUE(store.ok()) << store.status();
  const double xy[4][2] = {{2, 0}, {0, 2}, {-2, 0}, {0, -2}};
  for (int k = 0; k < 4; ++k) {
    Device anchor;
    anchor.id = absl::StrCat("A", k);
    anchor.role = DeviceRole::kAnchor;
    anchor.position = Position3{xy[k][0], xy[k][1], 0};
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
    samples.push_back(test::Exchange(tag, absl::StrCat("A", k), t_s, 2.0, {}, time_ns));
  }
  return samples;
}

// The tracker's clock for tests: it moves only when the test calls Advance, never on its own,
// so what the worker decides at a deadline does not depend on how much real time the test (or
// a loaded machine) took between two steps.
struct TestClock {
  std::atomic<int64_t> offset_ms{0};
  std::function<std::chrono::steady_clock::time_point()> Now() {
    return [this] {
      return std::chrono::steady_clock::time_point{} + std::chrono::milliseconds(offset_ms);
    };
  }
  void Advance(std::chrono::milliseconds by) { offset_ms += by.count(); }
};

// Polls the worker's stats until `done` (no timing asserted: the deadline only ends a hang).
bool WaitFor(const PositionTracker& tracker, const std::function<bool(const TrackerStats&)>& done);

// Waits until the worker has finished two more passes: the first may have begun before the
// clock moved, the second saw it.
bool WaitForTwoPasses(const PositionTracker& tracker) {
  const int64_t seen = tracker.stats().passes;
  return WaitFor(tracker, [seen](const TrackerStats& s) { return s.passes >= seen + 2; });
}

bool WaitFor(const PositionTracker& tracker, const std::function<bool(const TrackerStats&)>& done) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < deadline) {
    if (done(tracker.stats())) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

TEST(PositionTrackerTest, HoldsAtMostMaxTagsAndAnEvictedTagGetsFixesAgain) {
  storage::test::TempDir dir;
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
  std::vector<PositionFix> fixes;
  for (int k = 0; k < 600 && fixes.empty(); ++k) {  // 60 s: only ends a hang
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
  storage::test::TempDir dir;
  auto store = OpenSite(dir);
  // A clock that runs (epoch deadlines need it) and jumps ahead when the test says.
  std::atomic<int64_t> elapsed_s{0};
  TrackerOptions options;
  options.tag_idle = std::chrono::minutes(1);
  options.now = [&] { return std::chrono::steady_clock::now() + std::chrono::seconds(elapsed_s); };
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

// `rounds` rounds of `tag` every 100 ms with the four anchors, every sample stamped with the
// same wall time: a log replayed without time_ns.
std::vector<RangingSample> Replay(const std::string& tag, int rounds, const test::TagRadio& radio,
                                  int64_t wall_ns) {
  std::vector<RangingSample> samples;
  for (int r = 0; r < rounds; ++r) {
    for (int k = 0; k < 4; ++k) {
      samples.push_back(
          test::Exchange(tag, absl::StrCat("A", k), 3.0 + r * 0.1 + k * 1e-3, 2.0, radio, wall_ns));
    }
  }
  return samples;
}

TEST(PositionTrackerTest, ALogReplayedWithoutTimesGivesOneFixPerRoundOnTheTagsClock) {
  storage::test::TempDir dir;
  auto store = OpenSite(dir);
  // Every round here closes by being complete or by the next round: the epoch deadline has no
  // part in it. On the real clock a worker descheduled mid-round (a loaded machine) let the
  // deadline close a round early, and the count was off once; this clock never moves.
  TrackerOptions options;
  options.now = [] { return std::chrono::steady_clock::time_point{}; };
  PositionTracker tracker(*store, options);
  test::TagRadio initiator, responder, wrapping;
  responder.initiates = false;  // the anchors poll this tag
  responder.ppm = 15;
  wrapping.origin_ticks = kTimestampMask - static_cast<uint64_t>(SecondsToTicks(4.5));
  std::vector<RangingSample> all;
  for (const auto& [tag, radio] :
       {std::pair{"T0", initiator}, {"T1", responder}, {"T2", wrapping}}) {
    std::vector<RangingSample> log = Replay(tag, 30, radio, 5'000'000'000);
    // Within each round the gateway forwarded the exchanges in reverse order.
    for (size_t k = 0; k + 4 <= log.size(); k += 4)
      std::reverse(log.begin() + k, log.begin() + k + 4);
    all.insert(all.end(), log.begin(), log.end());
  }
  uint64_t cursor = 0;
  tracker.Offer(all);
  std::map<std::string, std::vector<int64_t>> times;
  for (int k = 0; k < 300 && tracker.stats().fixes < 90; ++k) {
    for (const PositionFix& f : tracker.WaitForFixes(&cursor, std::chrono::milliseconds(100))) {
      times[f.tag].push_back(f.time_ns);
      EXPECT_NEAR(f.x_m, 0, 0.01) << f.tag;
      EXPECT_EQ(f.anchors_used, 4) << f.tag;
    }
  }
  for (const PositionFix& f : tracker.WaitForFixes(&cursor, std::chrono::milliseconds(0))) {
    times[f.tag].push_back(f.time_ns);
  }
  for (const char* tag : {"T0", "T1", "T2"}) {
    SCOPED_TRACE(tag);
    ASSERT_EQ(times[tag].size(), 30u) << "one fix per round";
    std::sort(times[tag].begin(), times[tag].end());
    // The first sample to arrive (A3, reversed) maps to the replay's time; A0 ranged 3 ms before.
    EXPECT_EQ(times[tag][0], 4'997'000'000);
    for (size_t k = 1; k < times[tag].size(); ++k) {
      EXPECT_NEAR(static_cast<double>(times[tag][k] - times[tag][k - 1]), 1e8, 2e5)
          << "rounds 100 ms apart on the tag's clock";
    }
  }
  const TrackerStats stats = tracker.stats();
  EXPECT_EQ(stats.samples_late, 0);
  EXPECT_EQ(stats.epochs_complete, 3 * 29) << "every round after the first solved once complete";
  // Not FlushStore: a fix is counted in `fixes` just before it is queued for the history, so a
  // flush right after the count could return without the last of them.
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.fixes_stored >= 90; }))
      << "stored " << tracker.stats().fixes_stored << " of 90";
  auto track = store->positions().Track("T2");
  ASSERT_TRUE(track.ok());
  EXPECT_EQ(track->size(), 30u);
  EXPECT_EQ(tracker.stats().fixes_stored, 90);
}

TEST(PositionTrackerTest, ACompleteRoundIsSolvedAtOnceAnIncompleteOneByItsDeadline) {
  storage::test::TempDir dir;
  auto store = OpenSite(dir);
  TrackerOptions options;
  options.epoch_deadline = std::chrono::hours(1);  // only completeness can solve the second
  PositionTracker tracker(*store, options);
  tracker.Offer(Replay("T0", 2, {}, 5'000'000'000));
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.fixes == 2; }));
  EXPECT_EQ(tracker.stats().epochs_complete, 1);

  PositionTracker quick(*store, [] {
    TrackerOptions o;
    o.epoch_deadline = std::chrono::milliseconds(20);
    return o;
  }());
  std::vector<RangingSample> one = Replay("T1", 1, {}, 5'000'000'000);
  quick.Offer(one);  // the tag's first round: nothing says it is complete
  ASSERT_TRUE(WaitFor(quick, [](const TrackerStats& s) { return s.fixes == 1; }));
  EXPECT_EQ(quick.stats().epochs_deadline, 1);
  // Its straggler, one anchor again 2 ms later on the tag's clock: its round is solved.
  quick.Offer({test::Exchange("T1", "A2", 3.0025, 2.0, {}, 5'000'000'000)});
  ASSERT_TRUE(WaitFor(quick, [](const TrackerStats& s) { return s.samples_late == 1; }));
  EXPECT_EQ(quick.stats().fixes, 1);
}

TEST(PositionTrackerTest, DroppedSamplesAreCountedAndLoggedAsAWarning) {
  storage::test::TempDir dir;
  auto store = OpenSite(dir);
  TestClock clock;
  TrackerOptions options;
  options.queue_capacity = 3;
  options.stats_log_interval = std::chrono::seconds(60);
  options.now = clock.Now();
  ::testing::internal::CaptureStderr();
  {
    PositionTracker tracker(*store, options);
    tracker.Offer(Replay("T0", 1, {}, 5'000'000'000));  // 4 samples > 3: dropped whole
    EXPECT_EQ(tracker.stats().samples_dropped, 4);
    tracker.Offer({test::Exchange("T0", "A0", 3.0, 2.0, {}, 5'000'000'000)});
    ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.samples_offered == 5; }));
    ASSERT_TRUE(WaitForTwoPasses(tracker));   // the worker has started its log interval
    clock.Advance(std::chrono::seconds(61));  // and it is over
    ASSERT_TRUE(WaitForTwoPasses(tracker));   // and a pass has logged
  }
  const std::string log = ::testing::internal::GetCapturedStderr();
  EXPECT_NE(log.find("level=warn event=positions.stats"), std::string::npos) << log;
  EXPECT_NE(log.find("samples_dropped=4"), std::string::npos) << log;
}

TEST(PositionTrackerTest, AWatcherFallingBehindTheHistoryIsToldWhatItMissed) {
  storage::test::TempDir dir;
  auto store = OpenSite(dir);
  TrackerOptions options;
  options.published_history = 5;
  PositionTracker tracker(*store, options);
  tracker.Offer(Replay("T9", 1, {}, 5'000'000'000));
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.fixes == 1; }));
  uint64_t cursor = std::numeric_limits<uint64_t>::max();
  (void)tracker.WaitForFixes(&cursor, std::chrono::milliseconds(0));  // from now on
  tracker.Offer(Replay("T0", 12, {}, 5'000'000'000));
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.fixes == 13; }));
  uint64_t skipped = 0;
  std::vector<PositionFix> got =
      tracker.WaitForFixes(&cursor, std::chrono::milliseconds(0), &skipped);
  EXPECT_EQ(got.size(), 5u);
  EXPECT_EQ(skipped, 7u);
  EXPECT_EQ(tracker.stats().watcher_fixes_skipped, 7);
}

TEST(PositionTrackerTest, ARoundSplitAcrossAStalledGatewaysBatchesWaitsForItsRest) {
  storage::test::TempDir dir;
  auto store = OpenSite(dir);
  TestClock clock;  // only Advance moves it: every wait below is exactly as long as it says
  TrackerOptions options;
  options.epoch_deadline = std::chrono::milliseconds(20);
  options.now = clock.Now();
  PositionTracker tracker(*store, options);
  std::vector<RangingSample> round = Replay("T0", 1, {}, 5'000'000'000);
  for (RangingSample& s : round) s.gateway = "gw-1";
  tracker.Offer({round[0], round[1]});
  ASSERT_TRUE(WaitForTwoPasses(tracker));  // the round is open (opened at clock 0)
  // The gateway's next commit comes 100 ms later (five deadlines): nothing newer came from it
  // meanwhile, so the round waits for its other half.
  clock.Advance(std::chrono::milliseconds(100));
  ASSERT_TRUE(WaitForTwoPasses(tracker));  // a pass at clock 100 has expired the deadline
  EXPECT_EQ(tracker.stats().fixes, 0);
  EXPECT_EQ(tracker.stats().epochs_deadline, 0);
  tracker.Offer({round[2], round[3]});
  ASSERT_TRUE(WaitForTwoPasses(tracker));  // taken into the open round, still at clock 100
  EXPECT_EQ(tracker.stats().fixes, 0) << "the tag's first round: nothing says it is complete";
  // Past 10 deadlines (200 ms) after it opened the round waits no longer: solved, all four in it.
  clock.Advance(std::chrono::milliseconds(150));
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.fixes == 1; }));
  EXPECT_EQ(tracker.stats().epochs_deadline, 1);
  uint64_t cursor = 0;
  std::vector<PositionFix> fixes = tracker.WaitForFixes(&cursor, std::chrono::seconds(1));
  ASSERT_EQ(fixes.size(), 1u);
  EXPECT_EQ(fixes[0].anchors_used, 4);
  EXPECT_EQ(tracker.stats().samples_late, 0);

  // The same gateway sends on without the rest of T1's round: solved by the deadline with what
  // it has (three anchors) once gw-1 has sent something newer; the straggler is late.
  std::vector<RangingSample> other = Replay("T1", 1, {}, 5'000'000'000);
  for (RangingSample& s : other) s.gateway = "gw-1";
  tracker.Offer({other[0], other[1], other[2]});
  tracker.Offer({test::Exchange("T2", "A0", 3.0, 2.0, {}, 5'000'000'000)});  // gw "" != gw-1
  ASSERT_TRUE(WaitForTwoPasses(tracker));        // both taken: T1 and T2 open at clock 250
  clock.Advance(std::chrono::milliseconds(60));  // T1's deadline is past
  ASSERT_TRUE(WaitForTwoPasses(tracker));
  EXPECT_EQ(tracker.stats().epochs_deadline, 1) << "nothing newer from gw-1 yet: T1 waits on";
  RangingSample unrelated = test::Exchange("T3", "A0", 3.0, 2.0, {}, 5'000'000'000);
  unrelated.gateway = "gw-1";
  tracker.Offer({unrelated});
  ASSERT_TRUE(WaitForTwoPasses(tracker));  // taken: gw-1 has sent something newer
  EXPECT_EQ(tracker.stats().epochs_deadline, 1) << "T1's next deadline (clock 330) is not due";
  clock.Advance(std::chrono::milliseconds(30));  // and now it is
  // T1's round is solved now that gw-1 sent something newer; T2 and T3 wait for their
  // gateways until 10 deadlines (200 ms) after they opened, which this clock never reaches.
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.epochs_deadline == 2; }))
      << "deadline " << tracker.stats().epochs_deadline;
  fixes = tracker.WaitForFixes(&cursor, std::chrono::seconds(1));
  ASSERT_EQ(fixes.size(), 1u);
  EXPECT_EQ(fixes[0].tag, "T1");
  EXPECT_EQ(fixes[0].anchors_used, 3) << "solved with what it had";
  tracker.Offer({other[3]});
  ASSERT_TRUE(WaitFor(tracker, [](const TrackerStats& s) { return s.samples_late == 1; }))
      << "late " << tracker.stats().samples_late << ", deadline " << tracker.stats().epochs_deadline
      << ", skipped " << tracker.stats().epochs_skipped << ", fixes " << tracker.stats().fixes;
  ASSERT_TRUE(WaitForTwoPasses(tracker));
  EXPECT_EQ(tracker.stats().epochs_deadline, 2) << "T2 and T3 still wait for their gateways";
  EXPECT_EQ(tracker.stats().fixes, 2);
}

}  // namespace
}  // namespace uwb::live
