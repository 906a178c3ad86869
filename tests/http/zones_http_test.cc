// Zones over HTTP against the real server: an operator defines a zone with POST /api/v1/zones, a
// gateway streams a tag walking into and out of it over gRPC (the real ingest -> tracker -> zone
// monitor path, a real SQLite file), and a viewer sees ENTER then EXIT on the push feed's
// fence_events topic, the position updates of the tag while it is inside on a zone-filtered
// location_updates feed, the events at GET /api/v1/zone-events with its filters, and the
// occupancy in GET /api/v1/zones and /metrics. Roles and bad input get the gRPC errors.
#include "absl/strings/str_cat.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "tests/http/http_fixture.h"
#include "tests/zones/site_walk.h"
#include "uwb/v1/zones.pb.h"

namespace uwb {
namespace {

using test::FeedEvent;
using test::FeedReader;
using test::HttpGet;
using test::HttpSend;
using test::kOperatorToken;
using test::kViewerToken;
using test::Parse;

constexpr int64_t kStart = 1'700'000'000'000'000'000;
constexpr char kDock[] = R"({"id":"dock","polygon":[{"x_m":8,"y_m":3},{"x_m":12,"y_m":3},)"
                         R"({"x_m":12,"y_m":7},{"x_m":8,"y_m":7}]})";

// The room's anchors (surveyed, default delays: fixes are good without a calibration) and the
// tag, registered by the operator over HTTP.
void RegisterRoom(const UwbServer& server) {
  for (const zones::test::SiteAnchor& a : zones::test::RoomAnchors()) {
    const std::string body = absl::StrCat(
        R"({"id":")", a.id, R"(","role":"DEVICE_ROLE_ANCHOR","position":{"x_m":)", a.x_m,
        R"(,"y_m":)", a.y_m, R"(},"delay_ticks":)", kDefaultTotalDelayTicks, "}");
    httplib::Result r = HttpSend(server, "POST", "/api/v1/devices", kOperatorToken, body);
    ASSERT_TRUE(r && r->status == 201) << (r ? r->body : "no reply");
  }
  httplib::Result r = HttpSend(server, "POST", "/api/v1/devices", kOperatorToken,
                               absl::StrCat(R"({"id":"T0","role":"DEVICE_ROLE_TAG","delay_ticks":)",
                                            kDefaultTotalDelayTicks, "}"));
  ASSERT_TRUE(r && r->status == 201) << (r ? r->body : "no reply");
}

std::vector<v1::ZoneEvent> FenceEvents(const std::vector<FeedEvent>& events) {
  std::vector<v1::ZoneEvent> out;
  for (const FeedEvent& e : events) {
    if (e.name != "message") continue;
    const auto message = Parse<google::protobuf::Struct>(e.data);
    for (const google::protobuf::Value& item :
         message.fields().at("payload").list_value().values()) {
      std::string json;
      EXPECT_TRUE(google::protobuf::util::MessageToJsonString(item, &json).ok());
      out.push_back(Parse<v1::ZoneEvent>(json));
    }
  }
  return out;
}

std::string MetricLine(const UwbServer& server, const std::string& prefix) {
  httplib::Result r = HttpGet(server, "/metrics", kViewerToken);
  EXPECT_TRUE(r && r->status == 200);
  const std::string body = r ? r->body : "";
  const size_t at = body.find("\n" + prefix);
  return at == std::string::npos ? "" : body.substr(at + 1, body.find('\n', at + 1) - at - 1);
}

TEST(ZonesHttpTest, ATagWalkingThroughAZoneIsSeenOnTheFeedTheRoutesAndMetrics) {
  test::TempDir dir("http-zones");
  ServerConfig config = test::WithHttp();
  config.zones.hysteresis.margin_m = 0.3;
  config.zones.hysteresis.min_dwell_ns = 1'000'000'000;
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  RegisterRoom(*server);

  httplib::Result created = HttpSend(*server, "POST", "/api/v1/zones", kOperatorToken, kDock);
  ASSERT_TRUE(created && created->status == 201) << (created ? created->body : "no reply");
  EXPECT_EQ(Parse<v1::Zone>(created->body).polygon_size(), 4);
  ASSERT_EQ(HttpSend(*server, "POST", "/api/v1/zones", kOperatorToken,
                     R"({"id":"yard","polygon":[{"x_m":0,"y_m":8},{"x_m":1,"y_m":8},)"
                     R"({"x_m":1,"y_m":9}]})")
                ->status,
            201);

  FeedReader fences(*server, "/api/v1/feed?topic=fence_events", kViewerToken);
  FeedReader yard_fences(*server, "/api/v1/feed?topic=fence_events&zone_id=yard", kViewerToken);
  FeedReader in_dock(*server, "/api/v1/feed?topic=location_updates&zone_id=dock", kViewerToken);
  FeedReader everything(*server, "/api/v1/feed", kViewerToken);
  for (FeedReader* f : {&fences, &yard_fences, &in_dock, &everything}) {
    ASSERT_TRUE(f->WaitFor([](const auto& e) { return !e.empty() && e[0].name == "subscribed"; },
                           test::kWaitLimit));
  }

  uint64_t n = 0;
  test::IngestOverGrpc(*server, "gw-1", zones::test::Walk("T0", 2, 18, 5, kStart, &n));
  ASSERT_TRUE(
      fences.WaitFor([](const auto& e) { return FenceEvents(e).size() >= 2; }, test::kWaitLimit));
  const std::vector<v1::ZoneEvent> seen = FenceEvents(fences.events());
  ASSERT_EQ(seen.size(), 2u);
  EXPECT_EQ(seen[0].kind(), v1::ZONE_EVENT_KIND_ENTER);
  EXPECT_EQ(seen[1].kind(), v1::ZONE_EVENT_KIND_EXIT);
  for (const v1::ZoneEvent& e : seen) {
    EXPECT_EQ(e.zone_id(), "dock");
    EXPECT_EQ(e.tag_id(), "T0");
    EXPECT_GT(e.id(), 0);  // stored before it was pushed
  }

  // Every fix of the walk reached the unfiltered feed; the zone-filtered one got the fixes
  // between the confirmed enter and the confirmed exit, all near the dock (8..12 m, plus the
  // margin and the metre walked during each dwell).
  ASSERT_TRUE(everything.WaitFor(
      [](const auto& events) {
        return test::CountPositions(events) == 161;  // 16 m at 1 m/s, 10 Hz, both ends
      },
      test::kWaitLimit))
      << test::CountPositions(everything.events());
  // The last pushes arrive: the zone monitor has evaluated (and handed the zoned feed) every
  // fix, every subscription has read all it was published, and the readers got all they were
  // sent.
  auto received = [&] {
    const size_t events =
        FenceEvents(fences.events()).size() + FenceEvents(yard_fences.events()).size();
    return int64_t{test::CountPositions(everything.events())} +
           test::CountPositions(in_dock.events()) + static_cast<int64_t>(events);
  };
  ASSERT_TRUE(test::WaitUntil([&] {
    return test::MetricValue(*server, "uwb_zone_fixes_total") == 161 &&
           test::MetricValue(*server, "uwb_http_feed_queued_items") == 0 &&
           test::MetricValue(*server, "uwb_http_feed_items_sent_total") == received();
  })) << "sent "
      << test::MetricValue(*server, "uwb_http_feed_items_sent_total") << ", received "
      << received();
  std::vector<v1::TagPosition> inside;
  for (const FeedEvent& e : in_dock.events()) {
    if (e.name != "message") continue;
    for (const v1::TagPosition& p : test::PayloadPositions(e.data)) inside.push_back(p);
  }
  EXPECT_GE(inside.size(), 25u);
  EXPECT_LE(inside.size(), 60u);
  for (const v1::TagPosition& p : inside) {
    EXPECT_EQ(p.tag_id(), "T0");
    EXPECT_GT(p.position().x_m(), 8.0) << p.ShortDebugString();
    EXPECT_LT(p.position().x_m(), 13.6) << p.ShortDebugString();
  }
  for (const FeedEvent& e : yard_fences.events()) EXPECT_NE(e.name, "message") << e.data;

  // The same events from the history route, filtered by zone, tag and time.
  httplib::Result all =
      HttpGet(*server, "/api/v1/zone-events?zone_id=dock&tag_id=T0", kViewerToken);
  ASSERT_TRUE(all && all->status == 200) << (all ? all->body : "no reply");
  const auto history = Parse<v1::ListZoneEventsResponse>(all->body);
  ASSERT_EQ(history.events_size(), 2);
  EXPECT_EQ(history.events(0).id(), seen[0].id());
  EXPECT_EQ(history.events(1).id(), seen[1].id());
  httplib::Result before_exit = HttpGet(
      *server, absl::StrCat("/api/v1/zone-events?to=", history.events(1).time_ns()), kViewerToken);
  ASSERT_TRUE(before_exit && before_exit->status == 200);
  EXPECT_EQ(Parse<v1::ListZoneEventsResponse>(before_exit->body).events_size(), 1);
  EXPECT_EQ(Parse<v1::ListZoneEventsResponse>(
                HttpGet(*server, "/api/v1/zone-events?zone_id=yard", kViewerToken)->body)
                .events_size(),
            0);

  // Listed, empty again; the metrics agree.
  httplib::Result listed = HttpGet(*server, "/api/v1/zones", kViewerToken);
  ASSERT_TRUE(listed && listed->status == 200);
  const auto zones = Parse<v1::ListZonesResponse>(listed->body);
  ASSERT_EQ(zones.zones_size(), 2);
  EXPECT_EQ(zones.zones(0).id(), "dock");
  EXPECT_EQ(zones.zones(0).occupant_tag_ids_size(), 0);
  EXPECT_EQ(MetricLine(*server, "uwb_zone_events_total "), "uwb_zone_events_total 2");
  EXPECT_EQ(MetricLine(*server, "uwb_zone_occupants{zone=\"dock\"} "),
            "uwb_zone_occupants{zone=\"dock\"} 0");
  EXPECT_EQ(MetricLine(*server, "uwb_zone_fixes_total "), "uwb_zone_fixes_total 161");

  // Deleted, it is gone; its events stay.
  httplib::Result deleted = HttpSend(*server, "DELETE", "/api/v1/zones/dock", kOperatorToken, "");
  ASSERT_TRUE(deleted && deleted->status == 200) << (deleted ? deleted->body : "no reply");
  httplib::Result again = HttpSend(*server, "DELETE", "/api/v1/zones/dock", kOperatorToken, "");
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 404);
  EXPECT_NE(again->body.find("zone 'dock' does not exist"), std::string::npos) << again->body;
  EXPECT_EQ(Parse<v1::ListZoneEventsResponse>(
                HttpGet(*server, "/api/v1/zone-events?zone_id=dock", kViewerToken)->body)
                .events_size(),
            2);
}

TEST(ZonesHttpTest, RolesAndBadInputGetTheGrpcErrors) {
  test::TempDir dir("http-zones-bad");
  auto server = test::StartServer(dir, test::WithHttp());
  ASSERT_NE(server, nullptr);
  auto expect = [](const httplib::Result& r, int status, const std::string& code,
                   const std::string& part) {
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, status) << r->body;
    EXPECT_NE(r->body.find(absl::StrCat("\"code\":\"", code, "\"")), std::string::npos) << r->body;
    EXPECT_NE(r->body.find(part), std::string::npos) << r->body;
  };
  expect(HttpSend(*server, "POST", "/api/v1/zones", kViewerToken, kDock), 403, "PERMISSION_DENIED",
         "");
  expect(HttpSend(*server, "POST", "/api/v1/zones", "", kDock), 401, "UNAUTHENTICATED", "");
  expect(HttpSend(*server, "POST", "/api/v1/zones", kOperatorToken,
                  R"({"id":"two","polygon":[{"x_m":0,"y_m":0},{"x_m":1,"y_m":0}]})"),
         400, "INVALID_ARGUMENT", "zone 'two': polygon has 2 vertices; 3 to 1000 are accepted");
  expect(HttpSend(*server, "POST", "/api/v1/zones", kOperatorToken, R"({"id":"x","area":3})"), 400,
         "INVALID_ARGUMENT", "area");
  expect(HttpSend(*server, "POST", "/api/v1/zones", kOperatorToken, ""), 400, "INVALID_ARGUMENT",
         "needs a JSON uwb.v1.Zone");
  ASSERT_EQ(HttpSend(*server, "POST", "/api/v1/zones", kOperatorToken, kDock)->status, 201);
  expect(HttpSend(*server, "POST", "/api/v1/zones", kOperatorToken, kDock), 409, "ALREADY_EXISTS",
         "zone 'dock' already exists");
  expect(HttpSend(*server, "DELETE", "/api/v1/zones/dock", kViewerToken, ""), 403,
         "PERMISSION_DENIED", "");
  expect(HttpGet(*server, "/api/v1/zone-events?from=yesterday", kViewerToken), 400,
         "INVALID_ARGUMENT", "from='yesterday'");
  expect(HttpGet(*server, "/api/v1/zone-events?zone=dock", kViewerToken), 400, "INVALID_ARGUMENT",
         "zone");
  expect(HttpGet(*server, "/api/v1/zones", ""), 401, "UNAUTHENTICATED", "");
  // A feed filtered by a zone that does not exist would be silent forever: refused.
  expect(HttpGet(*server, "/api/v1/feed?topic=fence_events&zone_id=nowhere", kViewerToken), 404,
         "NOT_FOUND", "zone_id='nowhere' names no zone");
  expect(HttpGet(*server, "/api/v1/feed?topic=fences", kViewerToken), 400, "INVALID_ARGUMENT",
         "use one of location_updates, fence_events");
}

}  // namespace
}  // namespace uwb
