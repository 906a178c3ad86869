// The store's zones: polygons round-trip exactly, bad ones and taken ids are refused with
// nothing stored, events are kept in order with ids and filters, and the occupancy follows the
// events (and goes with a deleted zone, whose events stay). Real SQLite files.
#include "storage/zones.h"

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::TempDir;
using ::testing::HasSubstr;
using zones::EventKind;
using zones::Zone;
using zones::ZoneEvent;

std::unique_ptr<Store> Open(const TempDir& dir) {
  StoreOptions options;
  options.path = dir.File("uwb.db");
  options.durability = Durability::kNormal;
  options.now_ns = [] { return int64_t{1'700'000'000'000'000'000}; };
  auto store = Store::Open(options);
  EXPECT_TRUE(store.ok()) << store.status();
  return store.ok() ? std::move(*store) : nullptr;
}

Zone Square(const std::string& id, double x0, double size) {
  return Zone{id, {{x0, 0}, {x0 + size, 0}, {x0 + size, size}, {x0, size}}, {}, {}};
}

ZoneEvent Event(const std::string& zone, const std::string& tag, EventKind kind, int64_t t) {
  ZoneEvent e;
  e.zone = zone;
  e.tag = tag;
  e.kind = kind;
  e.time_ns = t;
  e.confirmed_ns = t + 1000;
  e.x_m = 1.25;
  e.y_m = -2.5;
  e.z_m = 0.75;
  return e;
}

TEST(StorageZonesTest, ZonesRoundTripExactlyAndSurviveReopening) {
  TempDir dir;
  Zone band{"mezz", {{0.1, 0.2}, {10.123456789012345, 0}, {5, 7.7}}, -0.5, 2.25};
  {
    auto store = Open(dir);
    auto created = store->zones().CreateZone(band);
    ASSERT_TRUE(created.ok()) << created.status();
    EXPECT_EQ(created->zone, band);
    EXPECT_EQ(created->created_ns, 1'700'000'000'000'000'000);
    ASSERT_TRUE(store->zones().CreateZone(Square("dock", 20, 5)).ok());
  }
  auto store = Open(dir);
  auto zones = store->zones().ListZones();
  ASSERT_TRUE(zones.ok()) << zones.status();
  ASSERT_EQ(zones->size(), 2u);
  EXPECT_EQ((*zones)[0].zone, Square("dock", 20, 5)) << "by id";
  EXPECT_EQ((*zones)[1].zone, band);
  EXPECT_TRUE((*zones)[1].occupants.empty());
}

// Pages of the zones: by id, each once, with their vertices and occupants.
TEST(StorageZonesTest, ZonePagesListEveryZoneOnceById) {
  TempDir dir;
  auto store = Open(dir);
  std::vector<std::string> ids;
  for (int k = 0; k < 7; ++k) {
    ids.push_back(absl::StrCat("z", k));
    ASSERT_TRUE(store->zones().CreateZone(Square(ids.back(), k * 10, 5)).ok());
  }
  std::vector<ZoneEvent> events = {Event("z4", "T1", EventKind::kEnter, 5000)};
  ASSERT_TRUE(store->zones().AppendEvents(events).ok());
  for (const int64_t limit : {1, 3, 7, 10}) {
    SCOPED_TRACE(limit);
    std::vector<zones::ZoneRecord> read;
    std::string after;
    for (int pages = 0;; ++pages) {
      ASSERT_LT(pages, 20);
      auto page = store->zones().ReadZonePage(after, limit);
      ASSERT_TRUE(page.ok()) << page.status();
      ASSERT_LE(static_cast<int64_t>(page->zones.size()), limit);
      read.insert(read.end(), page->zones.begin(), page->zones.end());
      if (!page->next_after) break;
      after = *page->next_after;
    }
    ASSERT_EQ(read.size(), 7u);
    for (size_t k = 0; k < read.size(); ++k) {
      EXPECT_EQ(read[k].zone, Square(ids[k], static_cast<double>(k) * 10, 5));
      EXPECT_EQ(read[k].occupants,
                k == 4 ? std::vector<std::string>{"T1"} : std::vector<std::string>{});
    }
  }
  EXPECT_EQ(store->zones().ReadZonePage("", 0).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(StorageZonesTest, BadPolygonsAndTakenIdsAreRefusedWithNothingStored) {
  TempDir dir;
  auto store = Open(dir);
  Zone bow{"bow", {{0, 0}, {10, 10}, {10, 0}, {0, 10}}, {}, {}};
  absl::StatusOr<zones::ZoneRecord> refused = store->zones().CreateZone(bow);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(), HasSubstr("zone 'bow': polygon edge 0"));
  ASSERT_TRUE(store->zones().CreateZone(Square("dock", 0, 5)).ok());
  refused = store->zones().CreateZone(Square("dock", 10, 5));
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(refused.status().message(),
            "zone 'dock' already exists; delete it first to redefine it");
  auto zones = store->zones().ListZones();
  ASSERT_TRUE(zones.ok());
  ASSERT_EQ(zones->size(), 1u);
  EXPECT_EQ((*zones)[0].zone, Square("dock", 0, 5)) << "the first definition is kept";
  EXPECT_EQ(store->zones().DeleteZone("nope").code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->zones().DeleteZone("nope").message(), "zone 'nope' does not exist");
}

TEST(StorageZonesTest, AtMostMaxZones) {
  TempDir dir;
  auto store = Open(dir);
  for (size_t k = 0; k < zones::kMaxZones; ++k) {
    ASSERT_TRUE(store->zones().CreateZone(Square(absl::StrCat("z", k), 0, 1)).ok()) << k;
  }
  absl::StatusOr<zones::ZoneRecord> refused = store->zones().CreateZone(Square("one-more", 0, 1));
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(refused.status().message(), HasSubstr("1000 zones exist, the most accepted"));
  ASSERT_TRUE(store->zones().DeleteZone("z0").ok());
  EXPECT_TRUE(store->zones().CreateZone(Square("one-more", 0, 1)).ok());
}

TEST(StorageZonesTest, EventsGetIdsAndTheOccupancyFollowsThem) {
  TempDir dir;
  auto store = Open(dir);
  ASSERT_TRUE(store->zones().CreateZone(Square("a", 0, 10)).ok());
  ASSERT_TRUE(store->zones().CreateZone(Square("b", 20, 10)).ok());
  std::vector<ZoneEvent> events = {Event("a", "T0", EventKind::kEnter, 100),
                                   Event("b", "T1", EventKind::kEnter, 110),
                                   Event("a", "T1", EventKind::kEnter, 120)};
  ASSERT_TRUE(store->zones().AppendEvents(events).ok());
  EXPECT_GT(events[0].id, 0);
  EXPECT_GT(events[1].id, events[0].id);
  EXPECT_GT(events[2].id, events[1].id);
  std::vector<ZoneEvent> exit = {Event("a", "T0", EventKind::kExit, 200)};
  ASSERT_TRUE(store->zones().AppendEvents(exit).ok());
  auto occupancy = store->zones().ListOccupancy();
  ASSERT_TRUE(occupancy.ok()) << occupancy.status();
  EXPECT_EQ(*occupancy, (std::vector<ZoneOccupant>{{"a", "T1", 120}, {"b", "T1", 110}}));
  auto zones = store->zones().ListZones();
  ASSERT_TRUE(zones.ok());
  EXPECT_EQ((*zones)[0].occupants, std::vector<std::string>{"T1"});
  EXPECT_EQ((*zones)[1].occupants, std::vector<std::string>{"T1"});

  auto all = store->zones().ListEvents({});
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), 4u);
  EXPECT_EQ((*all)[0], events[0]);
  EXPECT_EQ((*all)[3], exit[0]);

  // A deleted zone takes its occupancy along and keeps its events; a zone of the same name
  // created again starts empty, and an event of a zone that no longer exists is stored only.
  ASSERT_TRUE(store->zones().DeleteZone("a").ok());
  occupancy = store->zones().ListOccupancy();
  EXPECT_EQ(*occupancy, (std::vector<ZoneOccupant>{{"b", "T1", 110}}));
  std::vector<ZoneEvent> late = {Event("a", "T2", EventKind::kEnter, 300)};
  ASSERT_TRUE(store->zones().AppendEvents(late).ok());
  ASSERT_TRUE(store->zones().CreateZone(Square("a", 0, 10)).ok());
  zones = store->zones().ListZones();
  EXPECT_TRUE((*zones)[0].occupants.empty());
  EXPECT_EQ(store->zones().ListEvents({})->size(), 5u);
}

TEST(StorageZonesTest, EventQueriesFilterByTimeZoneTagAndLimit) {
  TempDir dir;
  auto store = Open(dir);
  std::vector<ZoneEvent> events;
  for (int k = 0; k < 10; ++k) {
    events.push_back(Event(k % 2 ? "a" : "b", k % 3 ? "T0" : "T1",
                           k % 4 < 2 ? EventKind::kEnter : EventKind::kExit, 1000 - k * 10));
  }
  ASSERT_TRUE(store->zones().AppendEvents(events).ok());
  auto times = [](const absl::StatusOr<std::vector<ZoneEvent>>& got) {
    std::vector<int64_t> t;
    for (const ZoneEvent& e : *got) t.push_back(e.time_ns);
    return t;
  };
  EXPECT_EQ(times(store->zones().ListEvents({})),
            (std::vector<int64_t>{910, 920, 930, 940, 950, 960, 970, 980, 990, 1000}))
      << "in time order, not insertion order";
  ZoneEventQuery q;
  q.from_ns = 930;
  q.to_ns = 970;  // half-open
  EXPECT_EQ(times(store->zones().ListEvents(q)), (std::vector<int64_t>{930, 940, 950, 960}));
  q.zone = "a";  // k odd: times 990, 970, 950, 930, 910
  EXPECT_EQ(times(store->zones().ListEvents(q)), (std::vector<int64_t>{930, 950}));
  q = {};
  q.tag = "T1";  // k % 3 == 0: 1000, 970, 940, 910
  q.limit = 3;
  EXPECT_EQ(times(store->zones().ListEvents(q)), (std::vector<int64_t>{910, 940, 970}));
  q = {};
  q.from_ns = 950;
  q.to_ns = 950;
  EXPECT_TRUE(store->zones().ListEvents(q)->empty());
}

TEST(StorageZonesTest, BadEventsAreRefusedWithNothingStored) {
  TempDir dir;
  auto store = Open(dir);
  std::vector<ZoneEvent> events = {Event("a", "T0", EventKind::kEnter, 1),
                                   Event("a", "T0", EventKind::kExit, 2)};
  events[1].y_m = NAN;
  absl::Status s = store->zones().AppendEvents(events);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(),
            "zone event 1 (zone 'a', tag 'T0'): y_m = nan is not accepted; expected finite metres");
  events = {Event("", "T0", EventKind::kEnter, 1)};
  EXPECT_EQ(store->zones().AppendEvents(events).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(store->zones().ListEvents({})->empty());
}

}  // namespace
}  // namespace uwb::storage
