// The MQTT feed against real Mosquitto brokers on loopback: the real server (in process, or the
// uwb-server binary where a crash or its log matters) positions a simulated walk and publishes;
// `mosquitto_sub` (a third-party client) receives. Skipped with a message where Debian's
// mosquitto is not installed.
#include <signal.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <regex>
#include <thread>

#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "server/core/dw1000_time.h"
#include "tests/mqtt/broker.h"
#include "tests/mqtt/site_support.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/mqtt.pb.h"

namespace uwb {
namespace {

using std::chrono::milliseconds;
using std::chrono::seconds;

#define SKIP_WITHOUT_MOSQUITTO()                                                                 \
  if (test::MosquittoBinary().empty() || test::MosquittoClientBinary("mosquitto_sub").empty()) { \
    GTEST_SKIP() << "mosquitto / mosquitto_sub not installed (Debian: apt-get install "          \
                    "mosquitto mosquitto-clients); the MQTT broker tests need them";             \
  }

sim::SiteParams Walk(int tags, double duration_s) {
  sim::SiteParams site;
  site.anchors = 6;
  site.tags = tags;
  site.anchor_samples_min = site.anchor_samples_max = 0;
  site.duration_s = duration_s;
  return site;
}

void RegisterAnchors(storage::Store& store, const sim::Simulation& sim) {
  ASSERT_TRUE(test::RegisterAnchors(store, sim).ok());
}

void Ingest(const client::Connection& c, const std::string& gateway,
            const std::vector<RangingSample>& samples) {
  client::GatewayOptions options;
  options.gateway_id = gateway;
  options.max_reconnects = 2;
  client::GatewayStream stream(c, options);
  for (const RangingSample& s : samples) ASSERT_TRUE(stream.Add(s).ok());
  ASSERT_TRUE(stream.Close().ok());
}

// As a live gateway sends them: each 50 ms of simulated time flushed at its wall-clock time.
void IngestLive(const client::Connection& c, const std::string& gateway,
                const std::vector<RangingSample>& samples) {
  client::GatewayOptions options;
  options.gateway_id = gateway;
  options.max_reconnects = 2;
  client::GatewayStream stream(c, options);
  const int64_t first_ns = samples.front().time_ns.value_or(0);
  const auto start = std::chrono::steady_clock::now();
  int64_t flushed_ns = first_ns;
  for (const RangingSample& s : samples) {
    const int64_t t = s.time_ns.value_or(0);
    if (t - flushed_ns >= 50'000'000) {
      ASSERT_TRUE(stream.Flush().ok());
      std::this_thread::sleep_until(start + std::chrono::nanoseconds(t - first_ns));
      flushed_ns = t;
    }
    ASSERT_TRUE(stream.Add(s).ok());
  }
  ASSERT_TRUE(stream.Close().ok());
}

ServerConfig Publishing(const test::Broker& broker, const std::string& site) {
  ServerConfig config = test::WithTestTokens();
  mqtt::MqttOptions& m = config.mqtt.emplace();
  m.broker = {"127.0.0.1", broker.port(), false};
  m.site = site;
  m.reconnect_max = milliseconds(500);
  m.stats_interval = milliseconds(500);
  return config;
}

v1::MqttTagLocation ParseLocation(const std::string& json) {
  v1::MqttTagLocation m;
  google::protobuf::util::JsonParseOptions strict;  // unknown fields are errors
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, &m, strict).ok()) << json;
  return m;
}

// time_ns of each tag's fixes as the store has them, in order.
std::map<std::string, std::vector<int64_t>> StoredFixTimes(storage::Store& store,
                                                           const std::vector<std::string>& tags) {
  std::map<std::string, std::vector<int64_t>> out;
  for (const std::string& tag : tags) {
    auto track = store.positions().Track(tag);
    if (!track.ok()) continue;
    for (const PositionFix& f : *track) out[tag].push_back(f.time_ns);
  }
  return out;
}

std::map<std::string, std::vector<int64_t>> ReceivedFixTimes(
    const std::vector<test::Message>& messages) {
  std::map<std::string, std::vector<int64_t>> out;
  for (const test::Message& m : messages) {
    if (m.topic.find("/location") == std::string::npos) continue;
    const v1::MqttTagLocation l = ParseLocation(m.payload);
    EXPECT_EQ(m.topic, "uwb/hall/tags/" + l.tag_id() + "/location");
    out[l.tag_id()].push_back(l.time_unix_ns());
  }
  return out;
}

bool Has(const std::vector<test::Message>& messages, const std::string& topic,
         const std::string& payload) {
  return std::any_of(messages.begin(), messages.end(), [&](const test::Message& m) {
    return m.topic == topic && m.payload == payload;
  });
}

// Waits until the tracker has solved the last epochs (idle flush) and the store stops growing.
std::map<std::string, std::vector<int64_t>> SettledFixes(storage::Store& store,
                                                         const std::vector<std::string>& tags) {
  std::map<std::string, std::vector<int64_t>> last;
  for (int k = 0; k < 50; ++k) {
    std::this_thread::sleep_for(milliseconds(300));
    auto now = StoredFixTimes(store, tags);
    if (now == last && !now.empty()) return now;
    last = now;
  }
  return last;
}

TEST(MqttFeedTest, EveryFixOfAWalkArrivesInOrderPerTagAndAThirdPartyParsesIt) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_walk");
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  test::Subscriber sub(dir.path(), "all", broker.port(), "uwb/hall/#");
  auto server = test::StartServer(dir, Publishing(broker, "hall"));
  ASSERT_NE(server, nullptr);
  ASSERT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/hall/server/status", "online"); }, seconds(5)));
  const sim::Simulation walk = sim::SimulateSite(Walk(3, 4), {}, {}, 5);
  RegisterAnchors(server->store(), walk);
  std::this_thread::sleep_for(milliseconds(1200));  // the tracker re-reads the anchors
  // In real time, as a site sends them: each fix is published before the tag's next one. (A
  // log ingested at once gives a burst in which latest-wins keeps only each tag's newest.)
  IngestLive(test::ConnectionTo(*server, test::kGatewayToken), "gw", walk.samples);
  const std::vector<std::string> tags = {"T0", "T1", "T2"};
  const auto stored = SettledFixes(server->store(), tags);
  ASSERT_EQ(stored.size(), 3u);
  ASSERT_TRUE(sub.WaitFor([&](auto m) { return ReceivedFixTimes(m) == stored; }, seconds(5)));
  for (const auto& [tag, times] : stored) {
    EXPECT_GT(times.size(), 30u) << tag;  // ~40 epochs at 10 Hz in 4 s
    EXPECT_TRUE(std::is_sorted(times.begin(), times.end())) << tag;
  }
  bool printed = false;
  for (const test::Message& m : sub.Messages()) {
    if (m.topic == "uwb/hall/tags/T1/location" && !printed) {
      std::printf("as published: %s %s\n", m.topic.c_str(), m.payload.c_str());
      printed = true;
    }
    // Locations at --mqtt-location-qos (0), the rest at --mqtt-qos (1); presence always 1.
    const bool location = m.topic.ends_with("/location");
    EXPECT_EQ(m.qos, location ? 0 : 1) << m.topic;
  }
  const v1::MqttPublisherStats stats = server->mqtt()->stats();
  EXPECT_EQ(stats.locations_overwritten() + stats.locations_dropped() + stats.locations_missed(),
            0);

  // A third party: Python's json module reads every payload and finds the units it expects.
  const std::string script = (dir.path() / "check.py").string();
  {
    std::FILE* f = std::fopen(script.c_str(), "w");
    std::fputs(
        "import json, sys\n"
        "n = 0\n"
        "for line in open(sys.argv[1]):\n"
        "    qos, topic, payload = line.rstrip('\\n').split(' ', 2)\n"
        "    if not topic.endswith('/location'): continue\n"
        "    d = json.loads(payload)\n"
        "    assert topic == 'uwb/hall/tags/%s/location' % d['tag_id'], topic\n"
        "    assert d['site'] == 'hall'\n"
        "    assert d['time'].endswith('Z') and int(d['time_unix_ns']) > 0\n"
        "    p = d['position']; float(p['x_m']); float(p['y_m']); float(p['z_m'])\n"
        "    assert 0 <= d['quality_percent'] <= 100\n"
        "    assert d['accuracy_radius_m'] >= 0 and d['anchors_used'] >= 3\n"
        "    assert 'calibration_job_id' in d and d['filtered'] is False\n"
        "    n += 1\n"
        "print(n)\n",
        f);
    std::fclose(f);
  }
  const std::string command = "python3 " + script + " " + sub.file().string() + " 2>&1";
  std::FILE* pipe = popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  char buffer[4096] = {0};
  const size_t n = std::fread(buffer, 1, sizeof buffer - 1, pipe);
  const int rc = pclose(pipe);
  size_t total = 0;
  for (const auto& [tag, times] : stored) total += times.size();
  EXPECT_EQ(rc, 0) << std::string(buffer, n);
  EXPECT_EQ(std::string(buffer, n), std::to_string(total) + "\n");
}

TEST(MqttFeedTest, LateSubscriberGetsEachTagsLatestRetainedLocation) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_retained");
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  ServerConfig config = Publishing(broker, "hall");
  config.mqtt->location_qos = 1;  // the other way round from the defaults: each flag is its own
  config.mqtt->qos = 0;
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const sim::Simulation walk = sim::SimulateSite(Walk(2, 2), {}, {}, 6);
  RegisterAnchors(server->store(), walk);
  std::this_thread::sleep_for(milliseconds(1200));
  Ingest(test::ConnectionTo(*server, test::kGatewayToken), "gw", walk.samples);
  const auto stored = SettledFixes(server->store(), {"T0", "T1"});
  ASSERT_EQ(stored.size(), 2u);
  std::this_thread::sleep_for(milliseconds(300));  // published
  // Subscribes only now: the broker hands over what it retained, one message per tag.
  test::Subscriber late(dir.path(), "late", broker.port(), "uwb/hall/tags/+/location");
  ASSERT_TRUE(late.WaitFor([](auto m) { return m.size() >= 2; }, seconds(5)));
  std::this_thread::sleep_for(milliseconds(200));
  const auto received = ReceivedFixTimes(late.Messages());
  ASSERT_EQ(received.size(), 2u);
  for (const auto& [tag, times] : received) {
    ASSERT_EQ(times.size(), 1u) << tag;
    EXPECT_EQ(times[0], stored.at(tag).back()) << tag << ": the latest fix is retained";
  }
  for (const test::Message& m : late.Messages()) EXPECT_EQ(m.qos, 1) << m.topic;
  // The retained presence and calibration too.
  test::Subscriber presence(dir.path(), "presence", broker.port(), "uwb/hall/+/+");
  ASSERT_TRUE(presence.WaitFor(
      [](auto m) {
        return Has(m, "uwb/hall/server/status", "online") &&
               std::any_of(m.begin(), m.end(),
                           [](auto& x) { return x.topic == "uwb/hall/calibration/active"; });
      },
      seconds(5)));
  for (const test::Message& m : presence.Messages()) {
    EXPECT_EQ(m.qos, m.topic == "uwb/hall/server/status" ? 1 : 0) << m.topic;
  }
}

// /metrics shows the publisher's counts next to everything else, for Prometheus.
TEST(MqttFeedTest, MetricsShowThePublishersCounts) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_metrics");
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  ServerConfig config = Publishing(broker, "hall");
  config.http.listen = "127.0.0.1:0";
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const sim::Simulation walk = sim::SimulateSite(Walk(2, 2), {}, {}, 6);
  RegisterAnchors(server->store(), walk);
  server->tracker().Invalidate();  // reads the anchors before the first sample
  Ingest(test::ConnectionTo(*server, test::kGatewayToken), "gw", walk.samples);
  const auto stored = SettledFixes(server->store(), {"T0", "T1"});
  int64_t fixes = 0;
  for (const auto& [tag, times] : stored) fixes += static_cast<int64_t>(times.size());
  ASSERT_GT(fixes, 20);
  auto metric = [&](const std::string& name) -> double {
    httplib::Client http("127.0.0.1", server->http_port());
    http.set_bearer_token_auth(test::kViewerToken);
    httplib::Result r = http.Get("/metrics");
    if (!r || r->status != 200) return -1;
    std::smatch m;
    if (!std::regex_search(r->body, m, std::regex("\n" + name + " ([0-9.e+]+)\n"))) return -2;
    return std::stod(m[1]);
  };
  for (int k = 0; k < 100 && metric("uwb_mqtt_messages_published_total") < fixes; ++k) {
    std::this_thread::sleep_for(milliseconds(50));
  }
  EXPECT_EQ(metric("uwb_mqtt_connected"), 1);
  EXPECT_GE(metric("uwb_mqtt_connects_total"), 1);
  EXPECT_EQ(metric("uwb_mqtt_locations_queued_total"), fixes);
  EXPECT_GE(metric("uwb_mqtt_messages_published_total"), fixes);
  EXPECT_EQ(metric("uwb_mqtt_locations_dropped_total"), 0);
  EXPECT_EQ(metric("uwb_mqtt_publish_errors_total"), 0);
  EXPECT_GE(metric("uwb_mqtt_queue_depth"), 0);
  broker.Stop();
  for (int k = 0; k < 100 && metric("uwb_mqtt_connected") != 0; ++k) {
    std::this_thread::sleep_for(milliseconds(50));
  }
  EXPECT_EQ(metric("uwb_mqtt_connected"), 0) << "a lost broker shows at once";
  EXPECT_GE(metric("uwb_mqtt_disconnects_total"), 1);
}

TEST(MqttFeedTest, CalibrationActivationIsPublishedRetained) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_calibration");
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  test::Subscriber sub(dir.path(), "cal", broker.port(), "uwb/hall/calibration/active");
  auto server = test::StartServer(dir, Publishing(broker, "hall"));
  ASSERT_NE(server, nullptr);
  ASSERT_TRUE(sub.WaitFor([](auto m) { return !m.empty(); }, seconds(5)));
  EXPECT_NE(sub.Messages()[0].payload.find("\"job_id\":\"0\""), std::string::npos);
  // A succeeded job, activated the way ActivateCalibration does it (the store's active row).
  storage::CalibrationStore& cal = server->store().calibrations();
  auto job = cal.CreateJob(calibration::Method::kBest, "{}");
  ASSERT_TRUE(job.ok());
  ASSERT_TRUE(cal.SetStatus(job->id, calibration::JobStatus::kRunning).ok());
  calibration::CalibrationResult result;
  result.devices = {{"A0", 32870, TicksToSeconds(32870) * 1e9, 0.2},
                    {"A1", 32880, TicksToSeconds(32880) * 1e9, 0.2}};
  ASSERT_TRUE(cal.Complete(job->id, result).ok());
  ASSERT_TRUE(cal.SetActive(job->id).ok());
  const std::string id = "\"job_id\":\"" + std::to_string(job->id) + "\"";
  ASSERT_TRUE(sub.WaitFor([&](auto m) { return m.back().payload.find(id) != std::string::npos; },
                          seconds(5)))
      << sub.Messages().back().payload;
  const std::string json = sub.Messages().back().payload;
  EXPECT_NE(json.find("\"method\":\"best\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"devices\":2"), std::string::npos) << json;
  EXPECT_NE(json.find("\"verdict\":\"good\""), std::string::npos) << json;
}

TEST(MqttFeedTest, ZoneEventsAreQueuedInOrderNeverCoalescedAndSurviveAnOutage) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_zones");
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  ServerConfig config = Publishing(broker, "hall");
  // Zone events are not retained: only a subscriber connected when they are delivered sees
  // them, so after the outage the subscriber must be back before the publisher. A fixed 3 s
  // backoff gives it that long (with 500 ms a loaded CI machine started mosquitto_sub too late).
  config.mqtt->reconnect_min = config.mqtt->reconnect_max = milliseconds(3000);
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  mqtt::MqttPublisher* mqtt = server->mqtt();
  ASSERT_NE(mqtt, nullptr);
  auto event = [](const std::string& tag, const std::string& kind) {
    google::protobuf::Struct e;  // any message: the zone monitor's will take its place
    (*e.mutable_fields())["tag_id"].set_string_value(tag);
    (*e.mutable_fields())["event"].set_string_value(kind);
    return e;
  };
  EXPECT_EQ(mqtt->PublishZoneEvent("dock/1", event("T0", "enter")).code(),
            absl::StatusCode::kInvalidArgument);
  test::Subscriber sub(dir.path(), "zones", broker.port(), "uwb/hall/zones/+/events");
  std::this_thread::sleep_for(milliseconds(300));
  ASSERT_TRUE(mqtt->PublishZoneEvent("dock", event("T0", "enter")).ok());
  ASSERT_TRUE(sub.WaitFor([](auto m) { return m.size() == 1; }, seconds(5)));
  EXPECT_EQ(sub.Messages()[0].topic, "uwb/hall/zones/dock/events");
  EXPECT_NE(sub.Messages()[0].payload.find(R"("event":"enter")"), std::string::npos);
  EXPECT_NE(sub.Messages()[0].payload.find(R"("tag_id":"T0")"), std::string::npos);
  // Broker away: events wait in the outbox (the same tag and zone three times: all kept).
  broker.Stop();
  for (const char* kind : {"exit", "enter", "exit"}) {
    ASSERT_TRUE(mqtt->PublishZoneEvent("dock", event("T0", kind)).ok());
  }
  ASSERT_TRUE(broker.Start());
  test::Subscriber after(dir.path(), "zones2", broker.port(), "uwb/hall/zones/+/events");
  // The publisher reconnects 3 s after it lost the broker, to this subscriber.
  ASSERT_TRUE(after.WaitFor([](auto m) { return m.size() == 3; }, seconds(10)))
      << after.Messages().size() << " events after the outage";
  const auto m = after.Messages();
  EXPECT_NE(m[0].payload.find("exit"), std::string::npos);
  EXPECT_NE(m[1].payload.find("enter"), std::string::npos);
  EXPECT_NE(m[2].payload.find("exit"), std::string::npos);
  EXPECT_EQ(mqtt->stats().events_dropped(), 0);
  EXPECT_EQ(mqtt->stats().events_queued(), 4);
}

TEST(MqttFeedTest, WillSaysOfflineWhenTheServerIsKilled) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_will");
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  test::Subscriber sub(dir.path(), "status", broker.port(), "uwb/+/server/status");
  test::ServerProcess server(
      {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", (dir.path() / "uwb.db").string(),
       "--mqtt-url", broker.url(), "--mqtt-site", "dock"},
      dir.path() / "server.log");
  ASSERT_TRUE(server.WaitForLog("event=mqtt.connected", seconds(10))) << server.Log();
  ASSERT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/dock/server/status", "online"); }, seconds(5)));
  EXPECT_EQ(server.Stop(SIGKILL), 128 + SIGKILL);
  ASSERT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/dock/server/status", "offline"); }, seconds(5)))
      << "no last will after SIGKILL";
  // Retained: a later subscriber learns it too.
  test::Subscriber late(dir.path(), "late", broker.port(), "uwb/dock/server/status");
  ASSERT_TRUE(
      late.WaitFor([](auto m) { return Has(m, "uwb/dock/server/status", "offline"); }, seconds(5)));
}

TEST(MqttFeedTest, BrokerOutageNeverStallsIngestAndTheLatestPositionsArriveAfter) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_outage");
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  ServerConfig config = Publishing(broker, "hall");
  config.mqtt->queue_capacity = 16;  // the outage fills it: latest-wins sheds the rest
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const sim::Simulation walk = sim::SimulateSite(Walk(2, 4), {}, {}, 8);
  RegisterAnchors(server->store(), walk);
  std::this_thread::sleep_for(milliseconds(1200));
  const auto gateway = test::ConnectionTo(*server, test::kGatewayToken);
  const size_t half = walk.samples.size() / 2;
  Ingest(gateway, "gw", {walk.samples.begin(), walk.samples.begin() + half});
  SettledFixes(server->store(), {"T0", "T1"});
  EXPECT_EQ(server->mqtt()->stats().connects(), 1);

  broker.Stop();  // persistence off: everything it retained is gone with it
  const auto started = std::chrono::steady_clock::now();
  Ingest(gateway, "gw", {walk.samples.begin() + half, walk.samples.end()});
  const double ingest_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  const auto stored = SettledFixes(server->store(), {"T0", "T1"});
  // Positions went on while the broker was away; the full outbox shed superseded locations.
  const v1::MqttPublisherStats away = server->mqtt()->stats();
  std::printf(
      "second half ingested in %.3f s with the broker down; outbox %lld, overwritten %lld\n",
      ingest_s, static_cast<long long>(away.queue_depth()),
      static_cast<long long>(away.locations_overwritten()));
  EXPECT_LT(ingest_s, 5.0);  // bounded far above its ~0.1 s: a stall would wait for the broker
  EXPECT_FALSE(away.connected());
  EXPECT_GT(away.locations_overwritten(), 20);
  for (const auto& [tag, times] : stored) EXPECT_GT(times.size(), 30u) << tag;

  ASSERT_TRUE(broker.Start());
  test::Subscriber sub(dir.path(), "after", broker.port(), "uwb/hall/tags/+/location");
  ASSERT_TRUE(sub.WaitFor(
      [&](auto m) {
        auto r = ReceivedFixTimes(m);
        return r.size() == 2 && r["T0"].back() == stored.at("T0").back() &&
               r["T1"].back() == stored.at("T1").back();
      },
      seconds(8)))
      << "the latest positions did not arrive after the broker came back";
  EXPECT_EQ(server->mqtt()->stats().connects(), 2);
  EXPECT_TRUE(server->mqtt()->stats().connected());
}

TEST(MqttFeedTest, RefusedCredentialsAreAClearLogLineAndTheServerKeepsServing) {
  SKIP_WITHOUT_MOSQUITTO();
  const std::string passwd = test::MosquittoClientBinary("mosquitto_passwd");
  if (passwd.empty()) GTEST_SKIP() << "mosquitto_passwd not installed";
  test::TempDir dir("mqtt_auth");
  const std::string users = (dir.path() / "users").string();
  ASSERT_EQ(std::system((passwd + " -b -c " + users + " site-a right-password").c_str()), 0);
  test::Broker broker(dir.path(), "broker", "allow_anonymous false\npassword_file " + users + "\n");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  auto write = [&](const std::string& name, const std::string& text) {
    const std::string path = (dir.path() / name).string();
    std::FILE* f = std::fopen(path.c_str(), "w");
    std::fputs(text.c_str(), f);
    std::fclose(f);
    return path;
  };
  const int port = test::FreeLoopbackPort();
  test::ServerProcess wrong(
      {"--insecure-no-auth", "--listen", "127.0.0.1:" + std::to_string(port), "--db",
       (dir.path() / "a.db").string(), "--mqtt-url", broker.url(), "--mqtt-site", "a",
       "--mqtt-username", "site-a", "--mqtt-password-file", write("wrong", "wrong-password\n")},
      dir.path() / "wrong.log");
  ASSERT_TRUE(wrong.WaitForLog("event=mqtt.connect_refused", seconds(10))) << wrong.Log();
  const auto lines = test::LinesWith(wrong.Log(), {"mqtt.connect_refused", "level=error"});
  ASSERT_FALSE(lines.empty()) << wrong.Log();
  EXPECT_NE(lines[0].find("not authorised"), std::string::npos) << lines[0];
  EXPECT_NE(lines[0].find("--mqtt-password-file"), std::string::npos) << lines[0];
  // Still serving: a gateway's samples are stored and acknowledged.
  const sim::Simulation walk = sim::SimulateSite(Walk(1, 1), {}, {}, 9);
  client::Connection c;
  c.server = "127.0.0.1:" + std::to_string(port);
  Ingest(c, "gw", walk.samples);
  EXPECT_FALSE(wrong.WaitExit(milliseconds(500)).has_value()) << wrong.Log();
  // The same broker takes the right password: the refusal was about the credentials.
  test::ServerProcess right(
      {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", (dir.path() / "b.db").string(),
       "--mqtt-url", broker.url(), "--mqtt-site", "b", "--mqtt-username", "site-a",
       "--mqtt-password-file", write("right", "right-password\n")},
      dir.path() / "right.log");
  EXPECT_TRUE(right.WaitForLog("event=mqtt.connected", seconds(10))) << right.Log();
}

TEST(MqttFeedTest, TwoSitesBridgedToACentralBrokerShowUnderTheirSiteNames) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_bridge");
  test::Broker central(dir.path(), "central");
  ASSERT_TRUE(central.Start()) << central.Log();
  auto bridge = [&](const std::string& site) {
    // What deploy/mqtt/site-broker.conf holds: this site's tree goes out to the central broker.
    return "connection to-central-" + site +
           "\naddress 127.0.0.1:" + std::to_string(central.port()) + "\ntopic uwb/" + site +
           "/# out 1\nremote_clientid bridge-" + site +
           "\ncleansession true\nrestart_timeout 1 5\nnotifications false\n";
  };
  test::Broker site_a(dir.path(), "site-a", bridge("a"));
  test::Broker site_b(dir.path(), "site-b", bridge("b"));
  ASSERT_TRUE(site_a.Start()) << site_a.Log();
  ASSERT_TRUE(site_b.Start()) << site_b.Log();
  test::Subscriber sub(dir.path(), "central", central.port(), "uwb/#");
  // The bridges connect within a moment; what a site publishes before is not forwarded, so a
  // probe goes through each until it arrives.
  const std::string pub = test::MosquittoClientBinary("mosquitto_pub");
  for (const test::Broker* site : {&site_a, &site_b}) {
    const std::string topic = site == &site_a ? "uwb/a/probe" : "uwb/b/probe";
    ASSERT_TRUE(sub.WaitFor(
        [&](auto m) {
          if (std::any_of(m.begin(), m.end(), [&](auto& x) { return x.topic == topic; })) {
            return true;
          }
          test::Child probe(pub,
                            {"-h", "127.0.0.1", "-p", std::to_string(site->port()), "-t", topic,
                             "-m", "probe", "-q", "1"},
                            dir.path() / "probe.log");
          std::this_thread::sleep_for(milliseconds(100));
          return false;
        },
        seconds(10)))
        << "bridge of " << topic << " did not connect";
  }

  test::TempDir dir_a("mqtt_bridge_a"), dir_b("mqtt_bridge_b");
  auto server_a = test::StartServer(dir_a, Publishing(site_a, "a"));
  auto server_b = test::StartServer(dir_b, Publishing(site_b, "b"));
  ASSERT_NE(server_a, nullptr);
  ASSERT_NE(server_b, nullptr);
  const sim::Simulation walk_a = sim::SimulateSite(Walk(2, 2), {}, {}, 10);
  const sim::Simulation walk_b = sim::SimulateSite(Walk(2, 2), {}, {}, 11);
  RegisterAnchors(server_a->store(), walk_a);
  RegisterAnchors(server_b->store(), walk_b);
  std::this_thread::sleep_for(milliseconds(1200));
  std::thread ingest_b(
      [&] { Ingest(test::ConnectionTo(*server_b, test::kGatewayToken), "gw-b", walk_b.samples); });
  Ingest(test::ConnectionTo(*server_a, test::kGatewayToken), "gw-a", walk_a.samples);
  ingest_b.join();
  const auto stored_a = SettledFixes(server_a->store(), {"T0", "T1"});
  const auto stored_b = SettledFixes(server_b->store(), {"T0", "T1"});
  ASSERT_EQ(stored_a.size(), 2u);
  ASSERT_EQ(stored_b.size(), 2u);
  auto latest = [](const std::vector<test::Message>& m, const std::string& topic) {
    int64_t t = -1;
    for (const test::Message& x : m) {
      if (x.topic == topic) t = ParseLocation(x.payload).time_unix_ns();
    }
    return t;
  };
  ASSERT_TRUE(sub.WaitFor(
      [&](auto m) {
        for (const char* tag : {"T0", "T1"}) {
          if (latest(m, std::string("uwb/a/tags/") + tag + "/location") !=
                  stored_a.at(tag).back() ||
              latest(m, std::string("uwb/b/tags/") + tag + "/location") !=
                  stored_b.at(tag).back()) {
            return false;
          }
        }
        return Has(m, "uwb/a/server/status", "online") && Has(m, "uwb/b/server/status", "online");
      },
      seconds(8)))
      << sub.Messages().size() << " messages on the central broker";
  for (const test::Message& m : sub.Messages()) {
    if (m.topic.find("/location") == std::string::npos) continue;
    const v1::MqttTagLocation l = ParseLocation(m.payload);
    EXPECT_EQ(m.topic, "uwb/" + l.site() + "/tags/" + l.tag_id() + "/location");
  }
}

}  // namespace
}  // namespace uwb

namespace uwb {
namespace {

// No broker needed below: refusals at start and how the server stops.

TEST(MqttStartTest, BadMqttFlagsAreUsageErrorsNamingFlagValueAndWhatIsAccepted) {
  test::TempDir dir("mqtt_flags");
  struct Case {
    std::vector<std::string> args;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {{"--mqtt-url", "tcp://h:1883"}, "--mqtt-url: 'tcp://h:1883' is not accepted"},
      {{"--mqtt-url", "mqtt://h", "--mqtt-site", "a/b"}, "--mqtt-site: 'a/b' is not accepted"},
      {{"--mqtt-url", "mqtt://h", "--mqtt-prefix", "uwb/#"}, "--mqtt-prefix: 'uwb/#'"},
      {{"--mqtt-url", "mqtt://h", "--mqtt-qos", "3"}, "--mqtt-qos: '3' is not accepted"},
      {{"--mqtt-url", "mqtt://h", "--mqtt-location-qos", "-1"},
       "--mqtt-location-qos: '-1' is not accepted"},
      {{"--mqtt-url", "mqtt://h", "--mqtt-retain", "yes"}, "use true or false"},
      {{"--mqtt-url", "mqtt://h", "--mqtt-queue", "0"}, "--mqtt-queue: '0'"},
      {{"--mqtt-url", "mqtt://h", "--mqtt-username", "u", "--mqtt-password-file",
        (dir.path() / "missing").string()},
       "--mqtt-password-file: '"},
      {{"--mqtt-url", "mqtt://h", "--mqtt-tls-ca", "/etc/hostname"}, "need an mqtts://"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {"--insecure-no-auth", "--db",
                                     (dir.path() / "uwb.db").string()};
    args.insert(args.end(), c.args.begin(), c.args.end());
    test::ServerProcess server(args, dir.path() / "server.log");
    EXPECT_EQ(server.WaitExit(seconds(10)), 2) << c.expected << "\n" << server.Log();
    EXPECT_NE(server.Log().find(c.expected), std::string::npos) << server.Log();
  }
  // Read from the environment, the variable is named.
  setenv("UWB_MQTT_QOS", "7", 1);
  test::ServerProcess server(
      {"--insecure-no-auth", "--db", (dir.path() / "uwb.db").string(), "--mqtt-url", "mqtt://h"},
      dir.path() / "env.log");
  EXPECT_EQ(server.WaitExit(seconds(10)), 2);
  unsetenv("UWB_MQTT_QOS");
  EXPECT_NE(server.Log().find("UWB_MQTT_QOS: '7'"), std::string::npos) << server.Log();
}

TEST(MqttStartTest, InProcessStartRefusesOptionsTheChecksRefuse) {
  test::TempDir dir("mqtt_options_start");
  ServerConfig config = test::WithTestTokens();
  config.listen = "127.0.0.1:0";
  config.store.path = (dir.path() / "uwb.db").string();
  config.mqtt.emplace().qos = 5;
  auto server = UwbServer::Start(config);
  ASSERT_FALSE(server.ok());
  EXPECT_NE(server.status().message().find("--mqtt-qos: '5'"), absl::string_view::npos)
      << server.status();
}

TEST(MqttStartTest, StopIsPromptWithTheBrokerUnreachableAndSaysOfflineWhenConnected) {
  test::TempDir dir("mqtt_stop");
  // Nothing listens on this port: the publisher retries with backoff meanwhile.
  test::ServerProcess lonely(
      {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", (dir.path() / "a.db").string(),
       "--mqtt-url", "mqtt://127.0.0.1:" + std::to_string(test::FreeLoopbackPort())},
      dir.path() / "lonely.log");
  ASSERT_TRUE(lonely.WaitForLog("event=mqtt.connect_failed", seconds(10))) << lonely.Log();
  ASSERT_TRUE(lonely.WaitForLog("event=server.started", seconds(10))) << lonely.Log();
  EXPECT_EQ(lonely.Stop(SIGTERM), 0) << lonely.Log();
  EXPECT_FALSE(test::LinesWith(lonely.Log(), {"event=server.stopped"}).empty()) << lonely.Log();
  if (test::MosquittoBinary().empty()) {
    GTEST_SKIP() << "mosquitto not installed: the connected half of this test needs it";
  }
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  test::Subscriber sub(dir.path(), "status", broker.port(), "uwb/+/server/status");
  test::ServerProcess server({"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db",
                              (dir.path() / "b.db").string(), "--mqtt-url", broker.url()},
                             dir.path() / "server.log");
  ASSERT_TRUE(server.WaitForLog("event=mqtt.connected", seconds(10))) << server.Log();
  ASSERT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/site/server/status", "online"); }, seconds(5)));
  EXPECT_EQ(server.Stop(SIGTERM), 0) << server.Log();
  // A clean stop sends no will: the server says offline itself before disconnecting.
  EXPECT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/site/server/status", "offline"); }, seconds(5)));
  EXPECT_FALSE(test::LinesWith(server.Log(), {"event=mqtt.stopped"}).empty()) << server.Log();
}

}  // namespace
}  // namespace uwb

namespace uwb {
namespace {

TEST(MqttTlsTest, ClientCertificateIsPresentedAndWithoutItTheBrokerRefuses) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_tls");
  const std::string d = dir.path().string();
  // A CA, the broker's certificate for localhost and a client certificate, by the openssl CLI.
  const std::string make =
      "cd " + d +
      " && openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=test-ca -keyout ca.key "
      "-out ca.crt"
      " && openssl req -newkey rsa:2048 -nodes -subj /CN=localhost -keyout server.key -out "
      "server.csr"
      " && printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\\n' > san.ext"
      " && openssl x509 -req -in server.csr -CA ca.crt -CAkey ca.key -CAcreateserial -days 1 "
      "-extfile san.ext -out server.crt"
      " && openssl req -newkey rsa:2048 -nodes -subj /CN=uwb-server -keyout client.key -out "
      "client.csr"
      " && openssl x509 -req -in client.csr -CA ca.crt -CAkey ca.key -CAcreateserial -days 1 "
      "-out client.crt"
      // The broker may drop root to its own user: let it read its files.
      " && chmod 755 . && chmod 644 ca.crt server.crt server.key) >/dev/null 2>&1";
  ASSERT_EQ(std::system(("(" + make).c_str()), 0) << "openssl failed";
  const int tls_port = test::FreeLoopbackPort();
  // Port one is plain for the test's subscriber; the TLS listener requires a client certificate.
  test::Broker broker(dir.path(), "broker",
                      "listener " + std::to_string(tls_port) + " 127.0.0.1\ncafile " + d +
                          "/ca.crt\ncertfile " + d + "/server.crt\nkeyfile " + d +
                          "/server.key\nrequire_certificate true\n");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  test::Subscriber sub(dir.path(), "status", broker.port(), "uwb/+/server/status");
  const std::string url = "mqtts://localhost:" + std::to_string(tls_port);
  test::ServerProcess with_cert(
      {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", d + "/a.db", "--mqtt-url", url,
       "--mqtt-site", "tls", "--mqtt-tls-ca", d + "/ca.crt", "--mqtt-tls-cert", d + "/client.crt",
       "--mqtt-tls-key", d + "/client.key"},
      dir.path() / "with.log");
  ASSERT_TRUE(with_cert.WaitForLog("event=mqtt.connected", seconds(10)))
      << with_cert.Log() << broker.Log();
  EXPECT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/tls/server/status", "online"); }, seconds(5)));
  test::ServerProcess without_cert(
      {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", d + "/b.db", "--mqtt-url", url,
       "--mqtt-site", "nocert", "--mqtt-tls-ca", d + "/ca.crt"},
      dir.path() / "without.log");
  ASSERT_TRUE(without_cert.WaitForLog("event=server.started", seconds(10)));
  std::this_thread::sleep_for(milliseconds(1500));
  EXPECT_TRUE(test::LinesWith(without_cert.Log(), {"event=mqtt.connected"}).empty())
      << without_cert.Log();
  EXPECT_FALSE(test::LinesWith(without_cert.Log(), {"event=mqtt.connect_failed"}).empty())
      << without_cert.Log();
  EXPECT_FALSE(without_cert.WaitExit(milliseconds(0)).has_value()) << "it keeps serving";
}

}  // namespace
}  // namespace uwb
