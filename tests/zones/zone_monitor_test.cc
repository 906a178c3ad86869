// The zone monitor on the real tracker and a real store: a tag walking through a zone gives
// exactly ENTER then EXIT to watchers, listeners and the store; zones reload; a restart resumes
// the stored occupancy; a watcher that falls behind skips (and is told); a store that refuses
// writes still publishes, counted.
#include "server/zones/zone_monitor.h"

#include <thread>

#include "gtest/gtest.h"
#include "tests/storage/test_util.h"
#include "tests/zones/site_walk.h"

namespace uwb::zones {
namespace {

constexpr int64_t kStart = 1'700'000'000'000'000'000;
constexpr int64_t kStep = 100'000'000;

Zone Square(const std::string& id, double x0, double y0, double size) {
  return Zone{id, {{x0, y0}, {x0 + size, y0}, {x0 + size, y0 + size}, {x0, y0 + size}}, {}, {}};
}

struct Site {
  storage::test::TempDir dir;
  std::unique_ptr<storage::Store> store;
  std::unique_ptr<live::PositionTracker> tracker;
  uint64_t n = 0;

  Site() { Open(); }
  void Open() {
    storage::StoreOptions options;
    options.path = dir.File("uwb.db");
    options.durability = storage::Durability::kNormal;
    auto opened = storage::Store::Open(options);
    EXPECT_TRUE(opened.ok()) << opened.status();
    store = std::move(*opened);
    EXPECT_TRUE(test::RegisterRoom(*store, {"T0"}).ok());
    tracker = std::make_unique<live::PositionTracker>(*store);
  }
  void Close() {
    tracker.reset();
    store.reset();
  }
};

ZoneMonitorOptions Options() {
  ZoneMonitorOptions o;
  o.hysteresis.margin_m = 0.3;
  o.hysteresis.min_dwell_ns = 1'000'000'000;
  o.poll = std::chrono::milliseconds(20);
  return o;
}

// Events from `cursor` until `count` have come (or 20 s passed: a hang, not a timing assert).
std::vector<ZoneEvent> Collect(ZoneMonitor& monitor, uint64_t* cursor, size_t count) {
  std::vector<ZoneEvent> all;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (all.size() < count && std::chrono::steady_clock::now() < deadline) {
    for (ZoneEvent& e : monitor.WaitForEvents(cursor, std::chrono::milliseconds(100))) {
      all.push_back(std::move(e));
    }
  }
  return all;
}

// Waits until the tracker has published `fixes` fixes and the monitor evaluated them.
void Settle(const Site& site, const ZoneMonitor& monitor, int64_t fixes) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (std::chrono::steady_clock::now() < deadline &&
         (site.tracker->stats().fixes < fixes || monitor.stats().fixes < fixes)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

TEST(ZoneMonitorTest, WalkThroughGivesEnterThenExitToWatchersListenersAndTheStore) {
  Site site;
  ASSERT_TRUE(site.store->zones().CreateZone(Square("dock", 8, 3, 4)).ok());  // x 8..12, y 3..7
  auto monitor = ZoneMonitor::Start(*site.store, *site.tracker, Options());
  ASSERT_TRUE(monitor.ok()) << monitor.status();
  std::vector<ZoneEvent> heard;
  std::mutex heard_mu;
  (*monitor)->AddListener([&](const ZoneEvent& e) {
    std::lock_guard lock(heard_mu);
    heard.push_back(e);
  });
  uint64_t cursor = UINT64_MAX;
  (void)(*monitor)->WaitForEvents(&cursor, std::chrono::milliseconds(0));

  site.tracker->Offer(test::Walk("T0", 2, 18, 5, kStart, &site.n));  // 161 fixes
  const std::vector<ZoneEvent> events = Collect(**monitor, &cursor, 2);
  ASSERT_EQ(events.size(), 2u);
  // Enter: inside by 0.3 m from x = 8.3 (epoch 63), confirmed 1 s later; exit: outside by more
  // than 0.3 m from x = 12.4 (epoch 104; x = 12.3 is at the margin, within fix noise).
  EXPECT_EQ(events[0].kind, EventKind::kEnter);
  EXPECT_EQ(events[0].zone, "dock");
  EXPECT_EQ(events[0].tag, "T0");
  EXPECT_NEAR(static_cast<double>(events[0].time_ns - kStart), 63.0 * kStep, 1.0 * kStep);
  EXPECT_EQ(events[0].confirmed_ns - events[0].time_ns, 10 * kStep);
  EXPECT_NEAR(events[0].x_m, 8.3, 0.11);
  EXPECT_NEAR(events[0].y_m, 5, 0.02);
  EXPECT_EQ(events[1].kind, EventKind::kExit);
  EXPECT_NEAR(static_cast<double>(events[1].time_ns - kStart), 103.5 * kStep, 1.0 * kStep);
  EXPECT_GT(events[0].id, 0);
  EXPECT_GT(events[1].id, events[0].id);

  Settle(site, **monitor, 161);
  EXPECT_TRUE((*monitor)->WaitForEvents(&cursor, std::chrono::milliseconds(0)).empty())
      << "nothing after the exit";
  {
    std::lock_guard lock(heard_mu);
    EXPECT_EQ(heard, events) << "listeners hear the same events, stored (ids set)";
  }
  auto stored = site.store->zones().ListEvents({});
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(*stored, events);
  EXPECT_TRUE(site.store->zones().ListOccupancy()->empty());
  const ZoneMonitorStats stats = (*monitor)->stats();
  EXPECT_EQ(stats.fixes, 161);
  EXPECT_EQ(stats.fixes_not_good, 0);
  EXPECT_EQ(stats.fixes_skipped, 0);
  EXPECT_EQ(stats.events, 2);
  EXPECT_EQ(stats.events_not_stored, 0);
  EXPECT_EQ(stats.zones, 1);
  EXPECT_EQ(stats.states, 0);
}

TEST(ZoneMonitorTest, FixListenersGetEveryFixWithTheZonesItsTagIsInsideAfterIt) {
  Site site;
  ASSERT_TRUE(site.store->zones().CreateZone(Square("dock", 8, 3, 4)).ok());
  auto monitor = ZoneMonitor::Start(*site.store, *site.tracker, Options());
  ASSERT_TRUE(monitor.ok()) << monitor.status();
  std::mutex mu;
  std::vector<ZonedFix> got;
  const int id = (*monitor)->AddFixListener([&](const std::vector<ZonedFix>& fixes) {
    std::lock_guard lock(mu);
    got.insert(got.end(), fixes.begin(), fixes.end());
  });
  uint64_t cursor = UINT64_MAX;
  (void)(*monitor)->WaitForEvents(&cursor, std::chrono::milliseconds(0));
  site.tracker->Offer(test::Walk("T0", 2, 18, 5, kStart, &site.n));  // 161 fixes
  const std::vector<ZoneEvent> events = Collect(**monitor, &cursor, 2);
  ASSERT_EQ(events.size(), 2u);
  Settle(site, **monitor, 161);
  {
    std::lock_guard lock(mu);
    ASSERT_EQ(got.size(), 161u);
    // Inside exactly from the fix that confirmed the enter up to the one before the fix that
    // confirmed the exit.
    for (const ZonedFix& z : got) {
      const bool inside =
          z.fix.time_ns >= events[0].confirmed_ns && z.fix.time_ns < events[1].confirmed_ns;
      EXPECT_EQ(z.zones, inside ? std::vector<std::string>{"dock"} : std::vector<std::string>{})
          << z.fix.time_ns;
    }
  }
  // Removed, it is never called again.
  (*monitor)->RemoveFixListener(id);
  site.tracker->Offer(test::Walk("T0", 18, 2, 5, kStart + 20'000'000'000, &site.n));
  Settle(site, **monitor, 322);
  std::lock_guard lock(mu);
  EXPECT_EQ(got.size(), 161u);
}

TEST(ZoneMonitorTest, ReloadPicksUpCreatedAndDeletedZones) {
  Site site;
  auto monitor = ZoneMonitor::Start(*site.store, *site.tracker, Options());
  ASSERT_TRUE(monitor.ok()) << monitor.status();
  uint64_t cursor = UINT64_MAX;
  (void)(*monitor)->WaitForEvents(&cursor, std::chrono::milliseconds(0));
  site.tracker->Offer(test::Walk("T0", 2, 10, 5, kStart, &site.n));  // no zone yet
  Settle(site, **monitor, 81);
  EXPECT_EQ((*monitor)->stats().events, 0);

  ASSERT_TRUE(site.store->zones().CreateZone(Square("dock", 8, 3, 4)).ok());
  ASSERT_TRUE((*monitor)->Reload().ok());
  site.tracker->Offer(test::Walk("T0", 10, 10, 5, kStart + 100 * kStep, &site.n));
  site.tracker->Offer(test::Walk("T0", 10, 11, 5, kStart + 101 * kStep, &site.n));
  const std::vector<ZoneEvent> entered = Collect(**monitor, &cursor, 1);
  ASSERT_EQ(entered.size(), 1u);
  EXPECT_EQ(entered[0].kind, EventKind::kEnter);
  EXPECT_EQ(site.store->zones().ListOccupancy()->size(), 1u);

  ASSERT_TRUE(site.store->zones().DeleteZone("dock").ok());
  ASSERT_TRUE((*monitor)->Reload().ok());
  site.tracker->Offer(test::Walk("T0", 11, 18, 5, kStart + 200 * kStep, &site.n));
  Settle(site, **monitor, 81 + 1 + 11 + 71);
  EXPECT_TRUE((*monitor)->WaitForEvents(&cursor, std::chrono::milliseconds(0)).empty())
      << "a deleted zone is left silently";
  EXPECT_EQ((*monitor)->stats().zones, 0);
  EXPECT_EQ((*monitor)->stats().states, 0);
}

TEST(ZoneMonitorTest, ARestartResumesTheStoredOccupancy) {
  Site site;
  ASSERT_TRUE(site.store->zones().CreateZone(Square("dock", 8, 3, 4)).ok());
  {
    auto monitor = ZoneMonitor::Start(*site.store, *site.tracker, Options());
    ASSERT_TRUE(monitor.ok()) << monitor.status();
    uint64_t cursor = 0;
    site.tracker->Offer(test::Walk("T0", 2, 10, 5, kStart, &site.n));  // stops inside
    ASSERT_EQ(Collect(**monitor, &cursor, 1).size(), 1u);
    Settle(site, **monitor, 81);
  }
  site.Close();
  site.Open();
  auto monitor = ZoneMonitor::Start(*site.store, *site.tracker, Options());
  ASSERT_TRUE(monitor.ok()) << monitor.status();
  EXPECT_EQ((*monitor)->stats().states, 1) << "T0 is in the dock";
  uint64_t cursor = 0;
  site.tracker->Offer(test::Walk("T0", 10, 18, 5, kStart + 100 * kStep, &site.n));
  const std::vector<ZoneEvent> events = Collect(**monitor, &cursor, 1);
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, EventKind::kExit) << "no second enter after the restart";
  Settle(site, **monitor, 81);
  EXPECT_EQ(site.store->zones().ListEvents({})->size(), 2u);
}

TEST(ZoneMonitorTest, AWatcherFallingBehindTheHistorySkipsAndIsTold) {
  Site site;
  ASSERT_TRUE(site.store->zones().CreateZone(Square("a", 4, 3, 3)).ok());
  ASSERT_TRUE(site.store->zones().CreateZone(Square("b", 12, 3, 3)).ok());
  ZoneMonitorOptions options = Options();
  options.published_history = 2;
  auto monitor = ZoneMonitor::Start(*site.store, *site.tracker, options);
  ASSERT_TRUE(monitor.ok()) << monitor.status();
  site.tracker->Offer(test::Walk("T0", 2, 18, 5, kStart, &site.n));
  Settle(site, **monitor, 161);
  ASSERT_EQ((*monitor)->stats().events, 4);
  uint64_t cursor = 0;
  int64_t skipped = -1;
  const std::vector<ZoneEvent> kept =
      (*monitor)->WaitForEvents(&cursor, std::chrono::milliseconds(0), &skipped);
  EXPECT_EQ(skipped, 2);
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].zone, "b");
  EXPECT_EQ(kept[0].kind, EventKind::kEnter);
  EXPECT_EQ(kept[1].kind, EventKind::kExit);
  EXPECT_EQ(site.store->zones().ListEvents({})->size(), 4u) << "the store has them all";
}

TEST(ZoneMonitorTest, EventsTheStoreRefusesArePublishedAndCounted) {
  Site site;
  ASSERT_TRUE(site.store->zones().CreateZone(Square("dock", 8, 3, 4)).ok());
  auto monitor = ZoneMonitor::Start(*site.store, *site.tracker, Options());
  ASSERT_TRUE(monitor.ok()) << monitor.status();
  {
    // Behind the store's back, so that every append of events fails.
    storage::test::RawDb raw(site.dir.File("uwb.db"));
    raw.Exec("DROP TABLE zone_events");
  }
  uint64_t cursor = 0;
  site.tracker->Offer(test::Walk("T0", 2, 18, 5, kStart, &site.n));
  const std::vector<ZoneEvent> events = Collect(**monitor, &cursor, 2);
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].kind, EventKind::kEnter);
  EXPECT_EQ(events[0].id, 0) << "not stored";
  EXPECT_EQ(events[1].id, 0);
  Settle(site, **monitor, 161);
  EXPECT_EQ((*monitor)->stats().events_not_stored, 2);
  EXPECT_EQ((*monitor)->stats().events, 2);
}

TEST(ZoneMonitorTest, BadHysteresisIsRefusedAtStart) {
  Site site;
  ZoneMonitorOptions options = Options();
  options.hysteresis.margin_m = -1;
  auto monitor = ZoneMonitor::Start(*site.store, *site.tracker, options);
  EXPECT_EQ(monitor.status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace uwb::zones
