// The one JSON printer of the HTTP API, the push feed and MQTT: lengths rounded to 0.1 mm and
// printed in their few digits, everything else as protobuf's mapping prints it.
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/json_util.h"
#include "proto/json.h"
#include "uwb/v1/calibration.pb.h"
#include "uwb/v1/mqtt.pb.h"
#include "uwb/v1/positioning.pb.h"

namespace uwb {
namespace {

TEST(ProtoJsonTest, LengthsAreRoundedToATenthOfAMillimetreAndPrintedShort) {
  v1::TagPosition p;
  p.set_tag_id("T1");
  p.set_time_ns(1767225601004782011);
  p.mutable_position()->set_x_m(8.0710797273179882);
  p.mutable_position()->set_y_m(-5.24995);  // ties round away from zero
  p.mutable_position()->set_z_m(1.3);
  p.set_residual_rms_m(0.021074776277649872);
  p.set_dop(2.9217524139374267);
  p.set_horizontal_sigma_m(0.016475841140917324);
  const absl::StatusOr<std::string> json = proto_json::Print(p);
  ASSERT_TRUE(json.ok()) << json.status();
  EXPECT_NE(json->find("\"position\":{\"x_m\":8.0711,\"y_m\":-5.25,\"z_m\":1.3}"),
            std::string::npos)
      << *json;
  EXPECT_NE(json->find("\"residual_rms_m\":0.0211,\"dop\":2.922,"), std::string::npos) << *json;
  EXPECT_NE(json->find("\"horizontal_sigma_m\":0.0165,\"vertical_sigma_m\":0"), std::string::npos)
      << *json;
  // Whole-valued and unitless fields are untouched; zero values and empty lists are printed.
  EXPECT_NE(json->find("\"time_ns\":\"1767225601004782011\""), std::string::npos) << *json;
  EXPECT_NE(json->find("\"excluded_anchor_ids\":[]"), std::string::npos) << *json;
  // The message printed is a copy: the caller's keeps every digit (gRPC serves it).
  EXPECT_EQ(p.position().x_m(), 8.0710797273179882);
}

TEST(ProtoJsonTest, NestedAndRepeatedMessagesAreRoundedToo) {
  v1::ListLatestResponse list;
  for (int k = 0; k < 3; ++k) {
    list.add_positions()->mutable_position()->set_x_m(1.0 / 3 + k);
  }
  proto_json::RoundForDisplay(list);
  EXPECT_EQ(list.positions(0).position().x_m(), 0.3333);
  EXPECT_EQ(list.positions(2).position().x_m(), 2.3333);
}

TEST(ProtoJsonTest, FieldsWithoutALengthUnitKeepEveryDigit) {
  v1::DeviceDelay d;  // a calibration's delay is good to a fraction of a tick
  d.set_delay_ticks(32926.123456789);
  d.set_stderr_ticks(0.0123456789);
  proto_json::RoundForDisplay(d);
  EXPECT_EQ(d.delay_ticks(), 32926.123456789);
  EXPECT_EQ(d.stderr_ticks(), 0.0123456789);
  v1::MqttTagLocation m;
  m.set_accuracy_radius_m(0.123456);
  proto_json::RoundForDisplay(m);
  EXPECT_EQ(m.accuracy_radius_m(), 0.1235);
}

// Long lists at the top are printed element by element (protobuf's printer held a page of
// zones as a 115 MB tree): the text must be exactly what printing the whole message gives.
TEST(ProtoJsonTest, AListPrintedElementByElementIsTheWholeMessagesText) {
  v1::ListLatestResponse list;
  for (int k = 0; k < 4; ++k) {
    v1::TagPosition& p = *list.add_positions();
    p.set_tag_id(absl::StrCat("T", k));
    p.mutable_position()->set_x_m(1.0 / 3 + k);
    p.add_excluded_anchor_ids("A\"zones\":[]");  // a key-like string inside a value
  }
  list.mutable_stats()->set_fixes(7);
  v1::ListLatestResponse rounded = list;
  proto_json::RoundForDisplay(rounded);
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string whole;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(rounded, &whole, options).ok());
  const absl::StatusOr<std::string> json = proto_json::Print(list);
  ASSERT_TRUE(json.ok()) << json.status();
  EXPECT_EQ(*json, whole);
  // Without the other field set, it stays out as it would (no empty message appears).
  list.clear_stats();
  rounded.clear_stats();
  whole.clear();
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(rounded, &whole, options).ok());
  EXPECT_EQ(*proto_json::Print(list), whole);
  // An empty list and a list of one are printed whole.
  v1::ListLatestResponse one;
  *one.add_positions() = list.positions(0);
  ASSERT_TRUE(proto_json::Print(one).ok());
  EXPECT_NE(proto_json::Print(v1::ListLatestResponse())->find("\"positions\":[]"),
            std::string::npos);
}

}  // namespace
}  // namespace uwb
