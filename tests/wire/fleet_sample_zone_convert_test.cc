// Samples, devices and zones through the wire: what a client sends is what the domain gets,
// back and forth, and every refused field is named with what would be accepted.
#include <cmath>
#include <limits>

#include "gtest/gtest.h"
#include "server/wire/fleet_convert.h"
#include "server/wire/sample_convert.h"
#include "server/wire/zone_convert.h"

namespace uwb::wire {
namespace {

TEST(SampleConvertTest, RoundTripsAndZeroMeansNone) {
  RangingSample s;
  s.initiator = "T0";
  s.responder = "A1";
  s.timestamps = {1, 2, 3, 4, 5, (uint64_t{1} << 40) - 1};
  s.time_ns = 1'765'706'400'000'000'000;
  s.seq = 42;
  s.rx_power_dbm = -81.5;
  s.gateway = "gw-1";
  v1::Sample proto;
  SampleToProto(s, &proto);
  EXPECT_EQ(SampleFromProto(proto, "gw-1"), s);

  v1::Sample bare;  // time_ns 0, seq 0, no power: none of them
  bare.set_initiator("T0");
  const RangingSample none = SampleFromProto(bare, "gw-2");
  EXPECT_FALSE(none.time_ns.has_value());
  EXPECT_FALSE(none.seq.has_value());
  EXPECT_FALSE(none.rx_power_dbm.has_value());
  EXPECT_EQ(none.gateway, "gw-2");  // the stream's gateway, whatever the sample says
}

v1::Device Anchor() {
  v1::Device d;
  d.set_id("A0");
  d.set_role(v1::DEVICE_ROLE_ANCHOR);
  d.mutable_position()->set_x_m(1.5);
  d.mutable_position()->set_y_m(-2);
  d.mutable_position()->set_z_m(2.5);
  d.set_delay_ticks(32871.5);
  (*d.mutable_metadata())["room"] = "hall";
  return d;
}

TEST(FleetConvertTest, DeviceRoundTrips) {
  absl::StatusOr<Device> d = DeviceFromProto(Anchor());
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->role, DeviceRole::kAnchor);
  EXPECT_EQ(d->position, (Position3{1.5, -2, 2.5}));
  EXPECT_EQ(d->antenna_delay_ticks, std::optional<double>(32871.5));
  EXPECT_EQ(d->metadata.at("room"), "hall");
  v1::Device back;
  DeviceToProto(*d, &back);
  EXPECT_EQ(back.SerializeAsString(), Anchor().SerializeAsString());
}

TEST(FleetConvertTest, EachRefusedFieldIsNamed) {
  const struct {
    void (*spoil)(v1::Device&);
    const char* field;
  } cases[] = {
      {[](v1::Device& d) { d.set_id("A 0"); }, "device.id"},
      {[](v1::Device& d) { d.set_role(v1::DEVICE_ROLE_UNSPECIFIED); }, "device.role"},
      {[](v1::Device& d) { d.mutable_position()->set_y_m(std::nan("")); }, "device.position"},
      {[](v1::Device& d) { d.mutable_position()->set_z_m(2e6); }, "device.position"},
      {[](v1::Device& d) { d.set_delay_ticks(-1); }, "device.delay_ticks"},
      {[](v1::Device& d) { d.set_delay_ticks(200000); }, "device.delay_ticks"},
  };
  for (const auto& c : cases) {
    v1::Device d = Anchor();
    c.spoil(d);
    const absl::Status s = DeviceFromProto(d).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.field;
    EXPECT_EQ(s.message().substr(0, std::string(c.field).size()), c.field) << s.message();
  }
  v1::Device bare = Anchor();
  bare.clear_position();  // a jig anchor needs none
  bare.clear_delay_ticks();
  absl::StatusOr<Device> d = DeviceFromProto(bare);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_FALSE(d->position.has_value());
  EXPECT_FALSE(d->antenna_delay_ticks.has_value());
}

v1::Zone Square() {
  v1::Zone z;
  z.set_id("dock");
  for (auto [x, y] : {std::pair{0.0, 0.0}, {4.0, 0.0}, {4.0, 3.0}, {0.0, 3.0}}) {
    v1::Vertex* v = z.add_polygon();
    v->set_x_m(x);
    v->set_y_m(y);
  }
  z.set_z_min_m(0);
  z.set_z_max_m(2.5);
  return z;
}

TEST(ZoneConvertTest, ZoneRoundTripsWithTheServersFields) {
  absl::StatusOr<zones::Zone> z = ZoneFromProto(Square());
  ASSERT_TRUE(z.ok()) << z.status();
  zones::ZoneRecord record{*z, 123, {"T0", "T1"}};
  v1::Zone back;
  ZoneToProto(record, &back);
  v1::Zone expected = Square();
  expected.set_created_ns(123);
  expected.add_occupant_tag_ids("T0");
  expected.add_occupant_tag_ids("T1");
  EXPECT_EQ(back.SerializeAsString(), expected.SerializeAsString());
}

TEST(ZoneConvertTest, ServerFieldsAndBadPolygonsAreRefused) {
  v1::Zone z = Square();
  z.set_created_ns(5);
  EXPECT_NE(ZoneFromProto(z).status().message().find("set by the server"), absl::string_view::npos);
  z = Square();
  z.mutable_polygon()->DeleteSubrange(2, 2);  // two vertices
  EXPECT_EQ(ZoneFromProto(z).status().code(), absl::StatusCode::kInvalidArgument);
  z = Square();
  for (size_t k = 0; k <= zones::kMaxVertices; ++k) z.add_polygon()->set_x_m(1);
  const absl::Status many = ZoneFromProto(z).status();
  EXPECT_NE(many.message().find("3 to 1000"), absl::string_view::npos) << many.message();
}

TEST(ZoneConvertTest, EventCarriesItsKindTimesAndPosition) {
  zones::ZoneEvent e;
  e.id = 9;
  e.zone = "dock";
  e.tag = "T0";
  e.kind = zones::EventKind::kExit;
  e.time_ns = 10;
  e.confirmed_ns = 20;
  e.x_m = 1;
  e.y_m = 2;
  e.z_m = 0.5;
  v1::ZoneEvent p;
  ZoneEventToProto(e, &p);
  EXPECT_EQ(p.kind(), v1::ZONE_EVENT_KIND_EXIT);
  EXPECT_EQ(p.zone_id(), "dock");
  EXPECT_EQ(p.tag_id(), "T0");
  EXPECT_EQ(p.confirmed_ns(), 20);
  EXPECT_EQ(p.position().z_m(), 0.5);
}

}  // namespace
}  // namespace uwb::wire
