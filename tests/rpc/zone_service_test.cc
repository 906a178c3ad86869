// Zones through the real server: an operator defines a zone over gRPC, a gateway streams a tag
// walking into and out of it (the real ingest -> tracker -> zone monitor path, a real SQLite
// file), and a viewer sees exactly ENTER then EXIT on WatchZoneEvents and in ListZoneEvents
// (with its filters). Roles, bad zones and bad queries are refused with clear errors.
#include <chrono>
#include <thread>

#include "client/gateway_stream.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/test_server.h"
#include "tests/zones/site_walk.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb {
namespace {

using ::testing::HasSubstr;

constexpr int64_t kStart = 1'700'000'000'000'000'000;

v1::Zone Square(const std::string& id, double x0, double y0, double size) {
  v1::Zone z;
  z.set_id(id);
  for (const auto& [x, y] : {std::pair{x0, y0}, std::pair{x0 + size, y0},
                             std::pair{x0 + size, y0 + size}, std::pair{x0, y0 + size}}) {
    v1::Vertex* v = z.add_polygon();
    v->set_x_m(x);
    v->set_y_m(y);
  }
  return z;
}

std::unique_ptr<v1::Fleet::Stub> Fleet(const client::Connection& c) {
  return v1::Fleet::NewStub(*client::MakeChannel(c));
}

grpc::Status Create(const client::Connection& c, const v1::Zone& zone, v1::Zone* out = nullptr) {
  grpc::ClientContext context;
  test::ReadyCall(c, context);
  v1::CreateZoneRequest request;
  *request.mutable_zone() = zone;
  v1::Zone created;
  grpc::Status s = Fleet(c)->CreateZone(&context, request, &created);
  if (out != nullptr) *out = created;
  return s;
}

grpc::Status ListEvents(const client::Connection& c, const v1::ListZoneEventsRequest& request,
                        v1::ListZoneEventsResponse* response) {
  response->Clear();
  grpc::ClientContext context;
  test::ReadyCall(c, context);
  return Fleet(c)->ListZoneEvents(&context, request, response);
}

// The room's anchors and the tag, registered through Fleet (which tells the tracker at once).
void RegisterRoom(const client::Connection& op) {
  auto fleet = Fleet(op);
  auto add = [&](v1::Device d) {
    d.set_delay_ticks(kDefaultTotalDelayTicks);
    grpc::ClientContext context;
    test::ReadyCall(op, context);
    v1::CreateDeviceRequest request;
    *request.mutable_device() = d;
    v1::Device created;
    const grpc::Status s = fleet->CreateDevice(&context, request, &created);
    EXPECT_TRUE(s.ok()) << s.error_message();
  };
  for (const zones::test::SiteAnchor& a : zones::test::RoomAnchors()) {
    v1::Device d;
    d.set_id(a.id);
    d.set_role(v1::DEVICE_ROLE_ANCHOR);
    d.mutable_position()->set_x_m(a.x_m);
    d.mutable_position()->set_y_m(a.y_m);
    add(d);
  }
  v1::Device tag;
  tag.set_id("T0");
  tag.set_role(v1::DEVICE_ROLE_TAG);
  add(tag);
}

void Ingest(const client::Connection& c, const std::vector<RangingSample>& samples) {
  client::GatewayOptions options;
  options.gateway_id = "gw-1";
  options.max_reconnects = 2;
  client::GatewayStream stream(c, options);
  for (const RangingSample& s : samples) ASSERT_TRUE(stream.Add(s).ok());
  ASSERT_TRUE(stream.Close().ok());
}

TEST(ZoneServiceTest, TagWalkingInAndOutGivesEnterThenExitOnTheWatchAndInTheStore) {
  test::TempDir dir("zones");
  ServerConfig config = test::WithTestTokens();
  config.zones.hysteresis.margin_m = 0.3;
  config.zones.hysteresis.min_dwell_ns = 1'000'000'000;
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const client::Connection op = test::ConnectionTo(*server, test::kOperatorToken);
  RegisterRoom(op);
  const client::Connection gateway = test::ConnectionTo(*server, test::kGatewayToken);
  const client::Connection viewer = test::ConnectionTo(*server, test::kViewerToken);

  v1::Zone created;
  ASSERT_TRUE(Create(op, Square("dock", 8, 3, 4), &created).ok());  // x 8..12, y 3..7
  EXPECT_EQ(created.polygon_size(), 4);
  EXPECT_GT(created.created_ns(), 0);

  auto stub = Fleet(viewer);
  grpc::ClientContext watch_context;
  test::ReadyCall(viewer, watch_context);  // the deadline ends a hang, it is no timing assert
  v1::WatchZoneEventsRequest watch;
  watch.add_tag_ids("T0");
  auto watcher = stub->WatchZoneEvents(&watch_context, watch);
  // A watch sees the events after it started: once the server counts its stream slot, its
  // cursor is placed, so every event of the walk below reaches it.
  ASSERT_TRUE(test::PollUntil([&] {
    return server->stream_limits().open(edge::Role::kViewer) == 1;
  })) << "the watch was never taken";

  uint64_t n = 0;
  Ingest(gateway, zones::test::Walk("T0", 2, 18, 5, kStart, &n));  // 16 s of walking
  std::vector<v1::ZoneEvent> watched(2);
  ASSERT_TRUE(watcher->Read(&watched[0]));
  ASSERT_TRUE(watcher->Read(&watched[1]));
  EXPECT_EQ(watched[0].kind(), v1::ZONE_EVENT_KIND_ENTER);
  EXPECT_EQ(watched[1].kind(), v1::ZONE_EVENT_KIND_EXIT);
  for (const v1::ZoneEvent& e : watched) {
    EXPECT_EQ(e.zone_id(), "dock");
    EXPECT_EQ(e.tag_id(), "T0");
    EXPECT_GT(e.id(), 0);
    EXPECT_EQ(e.confirmed_ns() - e.time_ns(), 1'000'000'000) << "confirmed after the dwell";
    EXPECT_NEAR(e.position().y_m(), 5, 0.02);
  }
  // Entered at the margin inside (x 8.3, 6.3 s into the walk), left at the margin outside
  // (x 12.3-12.4), both within a fix of it.
  EXPECT_NEAR(watched[0].position().x_m(), 8.3, 0.11);
  EXPECT_NEAR((watched[0].time_ns() - kStart) / 1e9, 6.3, 0.11);
  EXPECT_NEAR(watched[1].position().x_m(), 12.35, 0.11);

  // Nothing else: the whole walk is evaluated (the monitor has every fix the tracker made of
  // it, the last solved by its epoch deadline), then the stream is quiet.
  EXPECT_TRUE(test::PollUntil([&] {
    const int64_t made = server->tracker().stats().fixes;
    return made >= 161 && server->zone_monitor().stats().fixes == made;
  })) << "tracker fixes "
      << server->tracker().stats().fixes << ", evaluated " << server->zone_monitor().stats().fixes;
  EXPECT_EQ(server->tracker().stats().fixes, 161);
  EXPECT_EQ(server->zone_monitor().stats().fixes, 161);
  EXPECT_EQ(server->zone_monitor().stats().events, 2);
  watch_context.TryCancel();
  v1::ZoneEvent extra;
  EXPECT_FALSE(watcher->Read(&extra)) << "an event after the exit: " << extra.ShortDebugString();

  v1::ListZoneEventsResponse stored;
  ASSERT_TRUE(ListEvents(viewer, {}, &stored).ok());
  ASSERT_EQ(stored.events_size(), 2);
  EXPECT_EQ(stored.events(0).SerializeAsString(), watched[0].SerializeAsString());
  EXPECT_EQ(stored.events(1).SerializeAsString(), watched[1].SerializeAsString());
  // The time filter is half-open on time_ns; zone and tag filters select.
  v1::ListZoneEventsRequest from_exit;
  from_exit.set_from_ns(watched[1].time_ns());
  ASSERT_TRUE(ListEvents(viewer, from_exit, &stored).ok());
  ASSERT_EQ(stored.events_size(), 1);
  EXPECT_EQ(stored.events(0).kind(), v1::ZONE_EVENT_KIND_EXIT);
  v1::ListZoneEventsRequest until_exit;
  until_exit.set_to_ns(watched[1].time_ns());
  until_exit.set_zone_id("dock");
  until_exit.set_tag_id("T0");
  ASSERT_TRUE(ListEvents(viewer, until_exit, &stored).ok());
  ASSERT_EQ(stored.events_size(), 1);
  EXPECT_EQ(stored.events(0).kind(), v1::ZONE_EVENT_KIND_ENTER);
  v1::ListZoneEventsRequest other_tag;
  other_tag.set_tag_id("T9");
  ASSERT_TRUE(ListEvents(viewer, other_tag, &stored).ok());
  EXPECT_EQ(stored.events_size(), 0);

  // The zone is listed, empty again; deleted, it is gone and its events stay.
  grpc::ClientContext list_context;
  test::ReadyCall(viewer, list_context);
  v1::ListZonesResponse zones;
  ASSERT_TRUE(stub->ListZones(&list_context, {}, &zones).ok());
  ASSERT_EQ(zones.zones_size(), 1);
  EXPECT_EQ(zones.zones(0).id(), "dock");
  EXPECT_EQ(zones.zones(0).occupant_tag_ids_size(), 0);
  grpc::ClientContext delete_context;
  test::ReadyCall(op, delete_context);
  v1::DeleteZoneRequest del;
  del.set_id("dock");
  v1::DeleteZoneResponse deleted;
  ASSERT_TRUE(Fleet(op)->DeleteZone(&delete_context, del, &deleted).ok());
  grpc::ClientContext again_context;
  test::ReadyCall(op, again_context);
  const grpc::Status missing = Fleet(op)->DeleteZone(&again_context, del, &deleted);
  EXPECT_EQ(missing.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(missing.error_message(), "zone 'dock' does not exist");
  ASSERT_TRUE(ListEvents(viewer, {}, &stored).ok());
  EXPECT_EQ(stored.events_size(), 2);
}

TEST(ZoneServiceTest, ManagementNeedsAnOperatorAndReadsAViewer) {
  test::TempDir dir("zones-roles");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  const client::Connection op = test::ConnectionTo(*server, test::kOperatorToken);
  const client::Connection viewer = test::ConnectionTo(*server, test::kViewerToken);
  const client::Connection gateway = test::ConnectionTo(*server, test::kGatewayToken);
  const client::Connection anonymous = test::ConnectionTo(*server, "");

  EXPECT_EQ(Create(viewer, Square("z", 0, 0, 1)).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Create(gateway, Square("z", 0, 0, 1)).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Create(anonymous, Square("z", 0, 0, 1)).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  ASSERT_TRUE(Create(op, Square("z", 0, 0, 1)).ok());
  {
    grpc::ClientContext context;
    test::ReadyCall(viewer, context);
    v1::DeleteZoneRequest del;
    del.set_id("z");
    v1::DeleteZoneResponse response;
    EXPECT_EQ(Fleet(viewer)->DeleteZone(&context, del, &response).error_code(),
              grpc::StatusCode::PERMISSION_DENIED);
  }
  for (const auto& [who, code] :
       {std::pair{viewer, grpc::StatusCode::OK}, std::pair{op, grpc::StatusCode::OK},
        std::pair{gateway, grpc::StatusCode::PERMISSION_DENIED}}) {
    grpc::ClientContext context;
    test::ReadyCall(who, context);
    v1::ListZonesResponse zones;
    EXPECT_EQ(Fleet(who)->ListZones(&context, {}, &zones).error_code(), code);
    v1::ListZoneEventsResponse events;
    EXPECT_EQ(ListEvents(who, {}, &events).error_code(), code);
  }
  {
    grpc::ClientContext context;
    test::ReadyCall(gateway, context);
    auto reader = Fleet(gateway)->WatchZoneEvents(&context, {});
    v1::ZoneEvent e;
    EXPECT_FALSE(reader->Read(&e));
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::PERMISSION_DENIED);
  }
  // An authorized watch is taken: the server holds its stream (then it is cancelled).
  ASSERT_EQ(server->stream_limits().open(edge::Role::kViewer), 0);
  auto stub = Fleet(viewer);
  grpc::ClientContext context;
  test::ReadyCall(viewer, context);
  auto reader = stub->WatchZoneEvents(&context, {});
  const grpc::Status held = test::ReadUntilHeld<v1::ZoneEvent>(
      context, *reader, [&] { return server->stream_limits().open(edge::Role::kViewer) == 1; });
  EXPECT_EQ(held.error_code(), grpc::StatusCode::CANCELLED) << held.error_message();
}

TEST(ZoneServiceTest, BadZonesAndQueriesAreRefusedNamingTheField) {
  test::TempDir dir("zones-bad");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  const client::Connection op = test::ConnectionTo(*server, test::kOperatorToken);

  auto refused = [&](const v1::Zone& zone, const std::string& part) {
    const grpc::Status s = Create(op, zone);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << zone.ShortDebugString();
    EXPECT_THAT(s.error_message(), HasSubstr(part));
  };
  v1::Zone bow = Square("bow", 0, 0, 10);
  std::swap(*bow.mutable_polygon(1), *bow.mutable_polygon(2));  // (0,0) (10,10) (10,0) (0,10)
  refused(bow, "zone 'bow': polygon edge 0 (vertex 0 -> 1) and edge 2 (vertex 2 -> 3) cross");
  v1::Zone two = Square("two", 0, 0, 1);
  two.mutable_polygon()->DeleteSubrange(2, 2);
  refused(two, "zone 'two': polygon has 2 vertices; 3 to 1000 are accepted");
  v1::Zone huge = Square("huge", 0, 0, 1);
  for (int k = 0; k < 2000; ++k) *huge.add_polygon() = huge.polygon(0);
  refused(huge, "polygon has 2004 vertices; 3 to 1000");
  refused(Square("has space", 0, 0, 1), "zone.id: 'has space' contains ' '");
  v1::Zone band = Square("band", 0, 0, 1);
  band.set_z_min_m(2);
  band.set_z_max_m(1);
  refused(band, "z_min_m = 2, z_max_m = 1 is not accepted; expected z_min_m < z_max_m");
  band.clear_z_max_m();
  refused(band, "only z_min_m is set");
  v1::Zone nan = Square("nan", 0, 0, 1);
  nan.mutable_polygon(3)->set_x_m(std::nan(""));
  refused(nan, "polygon[3].x_m = nan is not accepted; expected finite metres");
  v1::Zone occupied = Square("occupied", 0, 0, 1);
  occupied.add_occupant_tag_ids("T0");
  refused(occupied, "set by the server");

  ASSERT_TRUE(Create(op, Square("dock", 0, 0, 1)).ok());
  const grpc::Status taken = Create(op, Square("dock", 5, 5, 1));
  EXPECT_EQ(taken.error_code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_EQ(taken.error_message(), "zone 'dock' already exists; delete it first to redefine it");

  v1::ListZoneEventsRequest query;
  v1::ListZoneEventsResponse events;
  query.set_from_ns(20);
  query.set_to_ns(10);
  grpc::Status s = ListEvents(op, query, &events);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(),
            "from_ns = 20, to_ns = 10 is not accepted; expected from_ns < to_ns (0 = unbounded)");
  query = {};
  query.set_limit(-1);
  EXPECT_EQ(ListEvents(op, query, &events).error_message(),
            "limit = -1 is not accepted; expected 0 (a full page of 10000) or more");
  query = {};
  query.set_tag_id("bad tag");
  EXPECT_THAT(ListEvents(op, query, &events).error_message(),
              HasSubstr("tag_id: 'bad tag' contains ' '"));
}

TEST(ZoneServiceTest, ZoneWatchesCountAgainstTheRolesStreamLimit) {
  test::TempDir dir("zones-limit");
  ServerConfig config = test::WithTestTokens();
  config.stream_limits.max_viewer_streams = 1;
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const client::Connection viewer = test::ConnectionTo(*server, test::kViewerToken);
  grpc::ClientContext first_context;
  test::ReadyCall(viewer, first_context);
  auto stub = Fleet(viewer);
  auto first = stub->WatchZoneEvents(&first_context, {});
  // The second is sent once the first holds the only slot.
  ASSERT_TRUE(test::PollUntil([&] {
    return server->stream_limits().open(edge::Role::kViewer) == 1;
  })) << "the first watch was never taken";
  grpc::ClientContext second_context;
  test::ReadyCall(viewer, second_context);
  auto second = stub->WatchZoneEvents(&second_context, {});
  v1::ZoneEvent e;
  EXPECT_FALSE(second->Read(&e));
  const grpc::Status s = second->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  EXPECT_THAT(s.error_message(), HasSubstr("this zone event watch"));
  first_context.TryCancel();
  EXPECT_FALSE(first->Read(&e));
  EXPECT_EQ(first->Finish().error_code(), grpc::StatusCode::CANCELLED);
}

}  // namespace
}  // namespace uwb
