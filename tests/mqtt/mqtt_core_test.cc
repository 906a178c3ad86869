// The pure parts of the MQTT publisher, without a broker: topic names and their checks, the
// broker URL and options, the payload JSON (parsed back strictly and by field name), the
// quality score and the latest-wins outbox with its drop counting.
#include <cmath>
#include <filesystem>
#include <fstream>

#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "proto/json.h"
#include "server/mqtt/options.h"
#include "server/mqtt/outbox.h"
#include "server/mqtt/payloads.h"
#include "server/mqtt/topics.h"

namespace uwb::mqtt {
namespace {

TEST(TopicsTest, NamesEveryTopicUnderPrefixAndSite) {
  Topics t("acme/rtls", "hall-a");
  EXPECT_EQ(t.Location("T0"), "acme/rtls/hall-a/tags/T0/location");
  EXPECT_EQ(t.ZoneEvents("dock"), "acme/rtls/hall-a/zones/dock/events");
  EXPECT_EQ(t.CalibrationActive(), "acme/rtls/hall-a/calibration/active");
  EXPECT_EQ(t.Status(), "acme/rtls/hall-a/server/status");
  EXPECT_EQ(t.Stats(), "acme/rtls/hall-a/server/stats");
}

TEST(TopicsTest, RefusesLevelsThatWouldPublishElsewhere) {
  EXPECT_TRUE(ValidateTopicLevel("--mqtt-site", "hall-a").ok());
  for (const std::string& bad :
       std::vector<std::string>{"", "a/b", "a+", "#", std::string("a\0b", 3), std::string(129, 'x'),
                                "t\x01", "a\x7f", "\xff\xfe", "a\tb"}) {
    const absl::Status s = ValidateTopicLevel("--mqtt-site", bad);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(s.message().find("--mqtt-site"), absl::string_view::npos) << s.message();
  }
  EXPECT_TRUE(ValidateTopicPrefix("--mqtt-prefix", "acme/rtls").ok());
  for (const char* bad : {"", "/uwb", "uwb/", "a//b", "uwb/#", "+"}) {
    const absl::Status s = ValidateTopicPrefix("--mqtt-prefix", bad);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(s.message().find(std::string("'") + bad + "'"), absl::string_view::npos)
        << s.message();
  }
}

TEST(BrokerUrlTest, ParsesSchemesHostsAndPorts) {
  auto a = ParseBrokerUrl("--mqtt-url", "mqtt://broker.local");
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->host, "broker.local");
  EXPECT_EQ(a->port, 1883);
  EXPECT_FALSE(a->tls);
  a = ParseBrokerUrl("--mqtt-url", "mqtts://10.0.0.5:9883");
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->host, "10.0.0.5");
  EXPECT_EQ(a->port, 9883);
  EXPECT_TRUE(a->tls);
  a = ParseBrokerUrl("--mqtt-url", "mqtts://[::1]");
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->host, "::1");
  EXPECT_EQ(a->port, 8883);
  a = ParseBrokerUrl("--mqtt-url", "mqtt://[fe80::1]:1884");
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->port, 1884);
}

TEST(BrokerUrlTest, RefusesWhatItCannotUseNamingFieldAndValue) {
  for (const char* bad :
       {"tcp://h:1883", "h:1883", "mqtt://", "mqtt://h:", "mqtt://h:0", "mqtt://h:65536",
        "mqtt://h:x", "mqtt://user:pw@h", "mqtt://h/path", "mqtt://::1", "mqtt://[::1"}) {
    auto a = ParseBrokerUrl("UWB_MQTT_URL", bad);
    ASSERT_FALSE(a.ok()) << bad;
    EXPECT_EQ(a.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(a.status().message().find(std::string("UWB_MQTT_URL: '") + bad + "'"),
              absl::string_view::npos)
        << a.status().message();
    EXPECT_NE(a.status().message().find("mqtt://host[:port]"), absl::string_view::npos);
  }
}

class OptionsTest : public ::testing::Test {
 protected:
  std::filesystem::path dir_ = std::filesystem::path(::testing::TempDir()) / "mqtt_options";
  void SetUp() override { std::filesystem::create_directories(dir_); }
  std::string Write(const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name) << text;
    return (dir_ / name).string();
  }
};

TEST_F(OptionsTest, ChecksQosQueueTlsAndCredentials) {
  MqttOptions o;
  EXPECT_TRUE(ValidateOptions(o).ok());
  auto refused = [](const MqttOptions& o, const std::string& text) {
    const absl::Status s = ValidateOptions(o);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << text;
    EXPECT_NE(s.message().find(text), absl::string_view::npos) << s.message();
  };
  MqttOptions q = o;
  q.qos = 3;
  refused(q, "--mqtt-qos: '3'");
  MqttOptions lq = o;
  lq.location_qos = 3;
  refused(lq, "--mqtt-location-qos: '3'");
  MqttOptions tls = o;
  tls.tls_ca = Write("ca.pem", "x");
  refused(tls, "need an mqtts://");
  tls.broker.tls = true;
  EXPECT_TRUE(ValidateOptions(tls).ok());
  tls.tls_cert = Write("c.pem", "x");
  refused(tls, "go together");
  tls.tls_key = (dir_ / "missing.pem").string();
  refused(tls, "--mqtt-tls-key: '");
  MqttOptions pw = o;
  pw.password = "secret";
  refused(pw, "needs --mqtt-username");
}

TEST_F(OptionsTest, ReadsThePasswordFileFirstLine) {
  bool readable = false;
  auto p = ReadPasswordFile("--mqtt-password-file", Write("pw", "s3cret\r\nignored\n"), &readable);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(*p, "s3cret");
  std::filesystem::permissions(dir_ / "pw", std::filesystem::perms::owner_read);
  ASSERT_TRUE(ReadPasswordFile("f", (dir_ / "pw").string(), &readable).ok());
  EXPECT_FALSE(readable);
  std::filesystem::permissions(dir_ / "pw", std::filesystem::perms::others_read,
                               std::filesystem::perm_options::add);
  ASSERT_TRUE(ReadPasswordFile("f", (dir_ / "pw").string(), &readable).ok());
  EXPECT_TRUE(readable);
  auto empty = ReadPasswordFile("--mqtt-password-file", Write("empty", "\n"), &readable);
  EXPECT_NE(empty.status().message().find("empty first line"), absl::string_view::npos);
  auto missing = ReadPasswordFile("--mqtt-password-file", (dir_ / "nope").string(), &readable);
  EXPECT_NE(missing.status().message().find("cannot be read"), absl::string_view::npos);
}

PositionFix Fix() {
  PositionFix f;
  f.tag = "T7";
  f.time_ns = 1767225600123456789;  // 2026-01-01T00:00:00.123456789Z
  f.x_m = 1.25;
  f.y_m = -2.5;
  f.z_m = 1.1;
  f.anchors_used = 7;
  f.residual_rms_m = 0.012;
  f.dop = 1.4;
  f.calibration_id = 42;
  f.quality = "good";
  f.excluded_anchors = {"A3"};
  f.quality_reasons = "A3 range 0.41 m long, excluded";
  f.horizontal_sigma_m = 0.03;
  f.vertical_sigma_m = std::nan("");
  return f;
}

TEST(PayloadTest, LocationJsonHasUnitsInNamesAndParsesBack) {
  const auto json = proto_json::Print(LocationMessage("hall-a", Fix()));
  ASSERT_TRUE(json.ok()) << json.status();
  // Field names with units, RFC 3339 time, 64-bit integers as strings, one line.
  for (const char* part :
       {"\"site\":\"hall-a\"", "\"tag_id\":\"T7\"", "\"time\":\"2026-01-01T00:00:00.123456789Z\"",
        "\"time_unix_ns\":\"1767225600123456789\"", "\"x_m\":1.25", "\"y_m\":-2.5",
        "\"quality_percent\":94", "\"fix_quality\":\"FIX_QUALITY_GOOD\"",
        "\"accuracy_radius_m\":0.06", "\"vertical_sigma_m\":0", "\"anchors_used\":7",
        "\"excluded_anchor_ids\":[\"A3\"]", "\"calibration_job_id\":\"42\"",
        "\"filtered\":false"}) {
    EXPECT_NE(json->find(part), std::string::npos) << part << " in " << *json;
  }
  EXPECT_EQ(json->find('\n'), std::string::npos);
  EXPECT_EQ(json->find("NaN"), std::string::npos);
  v1::MqttTagLocation back;
  google::protobuf::util::JsonParseOptions strict;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(*json, &back, strict).ok());
  EXPECT_EQ(back.time_unix_ns(), Fix().time_ns);
  EXPECT_EQ(back.time().nanos(), 123456789);
  EXPECT_EQ(back.quality_reasons(0), "A3 range 0.41 m long, excluded");
  EXPECT_FALSE(back.has_tracked()) << "no tracking filter, no estimate";
}

TEST(PayloadTest, ATrackedFixCarriesTheFiltersEstimate) {
  PositionFix f = Fix();
  f.tracked = TrackedPosition{
      1.2345678, -2.5, 1.1, 0.8, -0.6, 0, 0.011, 0.05, 6, {"A3"}, TrackedPosition::State::kUpdated};
  const auto json = proto_json::Print(LocationMessage("hall-a", f));
  ASSERT_TRUE(json.ok()) << json.status();
  EXPECT_NE(json->find("\"tracked\":{\"position\":{\"x_m\":1.2346,\"y_m\":-2.5,\"z_m\":1.1},"
                       "\"vx_mps\":0.8,\"vy_mps\":-0.6,\"vz_mps\":0,\"horizontal_sigma_m\":0.011,"
                       "\"vertical_sigma_m\":0.05,\"ranges_used\":6,\"gated_anchor_ids\":[\"A3\"],"
                       "\"state\":\"TRACK_STATE_UPDATED\"}"),
            std::string::npos)
      << *json;
  EXPECT_NE(json->find("\"filtered\":false"), std::string::npos) << "position stays the raw fix";
}

TEST(PayloadTest, NoCalibrationIsJobZero) {
  const auto none = proto_json::Print(CalibrationMessage("s", std::nullopt, nullptr, 0));
  ASSERT_TRUE(none.ok());
  EXPECT_NE(none->find("\"job_id\":\"0\""), std::string::npos) << *none;
  calibration::CalibrationJob job;
  job.method = calibration::Method::kBest;
  job.verdict = {calibration::VerdictLevel::kGood, {}};
  const auto active = proto_json::Print(
      CalibrationMessage("s", storage::ActiveCalibration{7, 1767225600000000000}, &job, 20));
  ASSERT_TRUE(active.ok());
  for (const char* part : {"\"job_id\":\"7\"", "\"activated_time\":\"2026-01-01T00:00:00Z\"",
                           "\"method\":\"best\"", "\"verdict\":\"good\"", "\"devices\":20"}) {
    EXPECT_NE(active->find(part), std::string::npos) << part << " in " << *active;
  }
}

TEST(PayloadTest, QualityPercentFollowsChecksAndAccuracy) {
  EXPECT_EQ(QualityPercent(v1::FIX_QUALITY_GOOD, 0.04), 96);
  EXPECT_EQ(QualityPercent(v1::FIX_QUALITY_GOOD, 0.0), 50);  // unknown accuracy
  EXPECT_EQ(QualityPercent(v1::FIX_QUALITY_GOOD, 5.0), 1);   // still a good fix: never 0
  EXPECT_EQ(QualityPercent(v1::FIX_QUALITY_SUSPECT, 0.04), 50);
  EXPECT_EQ(QualityPercent(v1::FIX_QUALITY_SUSPECT, 0.8), 20);
  EXPECT_EQ(QualityPercent(v1::FIX_QUALITY_OUTSIDE_SITE, 0.04), 0);
  EXPECT_EQ(QualityPercent(v1::FIX_QUALITY_UNSPECIFIED, 0.04), 0);
}

OutboxMessage Location(const std::string& tag, const std::string& payload) {
  return {"t/" + tag, payload, 1, true, tag, std::nullopt};
}
OutboxMessage Event(const std::string& payload) {
  return {"e", payload, 1, false, "", std::nullopt};
}

// Every fix of a tag is sent while there is room (a subscriber sees each one, in order); only a
// full outbox sheds load, and then a location that a newer one of its tag supersedes goes first.
TEST(OutboxTest, EveryLocationWhileThereIsRoomLatestWinsWhenFull) {
  Outbox box(3);
  box.PutLatest(Location("A", "a1"));
  box.PutLatest(Location("B", "b1"));
  box.PutLatest(Location("A", "a2"));
  EXPECT_EQ(box.size(), 3u);
  EXPECT_EQ(box.stats().latest_overwritten, 0);
  box.PutLatest(Location("C", "c1"));  // full: a1, superseded by a2, goes (not b1, the oldest)
  EXPECT_EQ(box.stats().latest_overwritten, 1);
  EXPECT_EQ(box.stats().latest_dropped, 0);
  box.PutLatest(Location("D", "d1"));  // full, nothing superseded: the oldest location, b1
  EXPECT_EQ(box.stats().latest_dropped, 1);
  std::vector<std::string> order;
  while (auto m = box.Pop()) order.push_back(m->payload);
  EXPECT_EQ(order, (std::vector<std::string>{"a2", "c1", "d1"}));
  EXPECT_EQ(box.stats().latest_queued, 5);
}

TEST(OutboxTest, ASupersededLocationAlreadySentIsNotCountedTwice) {
  Outbox box(2);
  box.PutLatest(Location("A", "a1"));
  box.PutLatest(Location("A", "a2"));   // a1 superseded
  EXPECT_EQ(box.Pop()->payload, "a1");  // ...but sent before the outbox filled
  box.PutLatest(Location("B", "b1"));
  box.PutLatest(Location("C", "c1"));  // full: a1 is gone, so the oldest, a2, is dropped
  EXPECT_EQ(box.stats().latest_overwritten, 0);
  EXPECT_EQ(box.stats().latest_dropped, 1);
  EXPECT_EQ(box.Pop()->payload, "b1");
  EXPECT_EQ(box.Pop()->payload, "c1");
}

TEST(OutboxTest, FullDropsOldestLocationBeforeAnyEvent) {
  Outbox box(3);
  box.PutLatest(Location("A", "a"));
  EXPECT_TRUE(box.PutEvent(Event("e1")));
  box.PutLatest(Location("B", "b"));
  box.PutLatest(Location("C", "c"));  // full: A, the oldest location, goes
  EXPECT_EQ(box.stats().latest_dropped, 1);
  EXPECT_TRUE(box.PutEvent(Event("e2")));  // B goes
  EXPECT_EQ(box.stats().latest_dropped, 2);
  EXPECT_EQ(box.stats().events_dropped, 0);
  std::vector<std::string> order;
  while (auto m = box.Pop()) order.push_back(m->payload);
  EXPECT_EQ(order, (std::vector<std::string>{"e1", "c", "e2"}));
}

TEST(OutboxTest, EventsAreNeverCoalescedAndADropIsReported) {
  Outbox box(2);
  EXPECT_TRUE(box.PutEvent(Event("e1")));
  EXPECT_TRUE(box.PutEvent(Event("e2")));
  EXPECT_FALSE(box.PutEvent(Event("e3")));  // nothing but events: the oldest goes, reported
  EXPECT_EQ(box.stats().events_dropped, 1);
  EXPECT_EQ(box.stats().events_queued, 3);
  EXPECT_EQ(box.Pop()->payload, "e2");
  EXPECT_EQ(box.Pop()->payload, "e3");
}

TEST(OutboxTest, PutBackGoesFirstUnlessSuperseded) {
  Outbox box(4);
  box.PutLatest(Location("A", "a1"));
  box.PutLatest(Location("B", "b1"));
  OutboxMessage a = *box.Pop();
  box.PutBack(std::move(a));  // the send failed: first again
  EXPECT_EQ(box.Pop()->payload, "a1");
  OutboxMessage b = *box.Pop();
  box.PutLatest(Location("B", "b2"));
  box.PutBack(std::move(b));  // b2 is newer: b1 is not put back
  EXPECT_EQ(box.size(), 1u);
  EXPECT_EQ(box.Pop()->payload, "b2");
}

}  // namespace
}  // namespace uwb::mqtt
