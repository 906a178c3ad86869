// The MQTT feed against real Mosquitto brokers on loopback: the real server (in process, or the
// uwb-server binary where a crash or its log matters) positions a simulated walk and publishes;
// `mosquitto_sub` (a third-party client) receives. Skipped with a message where Debian's
// mosquitto is not installed.
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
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

// How long a wait on a condition may take before the test gives up: a bound against a hang
// (sanitizers and a loaded machine are many times slower), never a timing a test relies on.
constexpr seconds kBound(30);

// Waits until `done()` holds; false after kBound.
template <typename Done>
bool Eventually(Done done) {
  const auto deadline = std::chrono::steady_clock::now() + kBound;
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(milliseconds(10));
  }
  return true;
}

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

// The tracker's clock (TrackerOptions::now): the steady clock plus an offset that only the test
// moves, so that SettledFixes can make every open round's deadline due at once.
class TrackerClock {
 public:
  void Install(ServerConfig& config) {
    deadline_ = config.positioning.epoch_deadline;
    config.positioning.now = [offset = offset_] {
      return std::chrono::steady_clock::now() + std::chrono::nanoseconds(offset->load());
    };
  }
  // Beyond every deadline of a round open now: epoch_deadline, 10 x that at most while its
  // gateway has sent nothing later, and one more epoch_deadline to the check after that.
  void PassDeadlines() { offset_->fetch_add(std::chrono::nanoseconds(20 * deadline_).count()); }

 private:
  std::shared_ptr<std::atomic<int64_t>> offset_ = std::make_shared<std::atomic<int64_t>>(0);
  milliseconds deadline_{0};
};

ServerConfig Publishing(const test::Broker& broker, const std::string& site,
                        TrackerClock* clock = nullptr) {
  ServerConfig config = test::WithTestTokens();
  if (clock != nullptr) clock->Install(config);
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

// Waits until the tracker's worker has begun and finished a pass over its queue and deadlines
// after this call. A pass under way may have taken its queue before; the one after it cannot.
void WaitForPass(live::PositionTracker& tracker) {
  const int64_t before = tracker.stats().passes;
  ASSERT_TRUE(Eventually([&] {
    tracker.Offer({});  // no samples: only wakes the worker instead of its idle wait
    return tracker.stats().passes >= before + 2;
  })) << "the tracker made no pass";
}

// The fixes of every sample ingested so far, once all of them are stored. The ingest calls have
// returned, so every sample was acknowledged and, committed, offered to the tracker: a pass
// later the tracker has taken them; its clock moved beyond every deadline, a pass later every
// round left open is solved; then every fix it published is stored.
std::map<std::string, std::vector<int64_t>> SettledFixes(UwbServer& server, TrackerClock& clock,
                                                         const std::vector<std::string>& tags) {
  live::PositionTracker& tracker = server.tracker();
  WaitForPass(tracker);
  clock.PassDeadlines();
  WaitForPass(tracker);
  EXPECT_TRUE(Eventually([&] {
    const live::TrackerStats s = tracker.stats();
    return s.fixes_stored + s.fixes_not_stored >= s.fixes;
  }));
  EXPECT_EQ(tracker.stats().fixes_not_stored, 0);
  tracker.FlushStore();
  return StoredFixTimes(server.store(), tags);
}

// time_unix_ns of the last location in `messages` on `topic`; -1: none.
int64_t Latest(const std::vector<test::Message>& messages, const std::string& topic) {
  int64_t t = -1;
  for (const test::Message& m : messages) {
    if (m.topic == topic) t = ParseLocation(m.payload).time_unix_ns();
  }
  return t;
}

TEST(MqttFeedTest, EveryFixOfAWalkArrivesInOrderPerTagAndAThirdPartyParsesIt) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_walk");
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  test::Subscriber sub(dir.path(), "all", broker.port(), "uwb/hall/#");
  TrackerClock clock;
  auto server = test::StartServer(dir, Publishing(broker, "hall", &clock));
  ASSERT_NE(server, nullptr);
  // Through the subscription (retained or not): it is live before the first fix is published.
  ASSERT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/hall/server/status", "online"); }, kBound));
  const sim::Simulation walk = sim::SimulateSite(Walk(3, 4), {}, {}, 5);
  RegisterAnchors(server->store(), walk);
  server->tracker().Invalidate();  // reads the anchors before the first sample
  // In real time, as a site sends them: each fix is published before the tag's next one. (A
  // log ingested at once gives a burst in which latest-wins keeps only each tag's newest.)
  IngestLive(test::ConnectionTo(*server, test::kGatewayToken), "gw", walk.samples);
  const std::vector<std::string> tags = {"T0", "T1", "T2"};
  const auto stored = SettledFixes(*server, clock, tags);
  ASSERT_EQ(stored.size(), 3u);
  ASSERT_TRUE(sub.WaitFor([&](auto m) { return ReceivedFixTimes(m) == stored; }, kBound));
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
        "    if not line.endswith('\\n'): break  # still being written (a stats message)\n"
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
  TrackerClock clock;
  ServerConfig config = Publishing(broker, "hall", &clock);
  config.mqtt->location_qos = 1;  // the other way round from the defaults: each flag is its own
  config.mqtt->qos = 0;
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  // Sees the locations as they come: once it has each tag's latest, the broker retains it.
  test::Subscriber witness(dir.path(), "witness", broker.port(), "uwb/hall/tags/+/location");
  const sim::Simulation walk = sim::SimulateSite(Walk(2, 2), {}, {}, 6);
  RegisterAnchors(server->store(), walk);
  server->tracker().Invalidate();  // reads the anchors before the first sample
  Ingest(test::ConnectionTo(*server, test::kGatewayToken), "gw", walk.samples);
  const auto stored = SettledFixes(*server, clock, {"T0", "T1"});
  ASSERT_EQ(stored.size(), 2u);
  ASSERT_TRUE(witness.WaitFor(
      [&](auto m) {
        return Latest(m, "uwb/hall/tags/T0/location") == stored.at("T0").back() &&
               Latest(m, "uwb/hall/tags/T1/location") == stored.at("T1").back();
      },
      kBound))
      << "the latest locations were not published";
  // Subscribes only now: the broker hands over what it retained, one message per tag.
  test::Subscriber late(dir.path(), "late", broker.port(), "uwb/hall/tags/+/location");
  ASSERT_TRUE(late.WaitFor([](auto m) { return m.size() >= 2; }, kBound));
  // Past a probe sent after the subscription: anything else the broker had for it is in too.
  ASSERT_TRUE(late.WaitSubscribed());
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
      kBound));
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
  TrackerClock clock;
  ServerConfig config = Publishing(broker, "hall", &clock);
  config.http.listen = "127.0.0.1:0";
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const sim::Simulation walk = sim::SimulateSite(Walk(2, 2), {}, {}, 6);
  RegisterAnchors(server->store(), walk);
  server->tracker().Invalidate();  // reads the anchors before the first sample
  Ingest(test::ConnectionTo(*server, test::kGatewayToken), "gw", walk.samples);
  const auto stored = SettledFixes(*server, clock, {"T0", "T1"});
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
  ASSERT_EQ(server->tracker().stats().fixes, fixes);
  // Every fix queued and handed to the client library (published counts the presence,
  // calibration and stats messages too).
  EXPECT_TRUE(Eventually([&] {
    return metric("uwb_mqtt_locations_queued_total") == fixes &&
           metric("uwb_mqtt_messages_published_total") >= fixes;
  }));
  EXPECT_EQ(metric("uwb_mqtt_connected"), 1);
  EXPECT_GE(metric("uwb_mqtt_connects_total"), 1);
  EXPECT_EQ(metric("uwb_mqtt_locations_queued_total"), fixes);
  EXPECT_GE(metric("uwb_mqtt_messages_published_total"), fixes);
  EXPECT_EQ(metric("uwb_mqtt_locations_dropped_total"), 0);
  EXPECT_EQ(metric("uwb_mqtt_publish_errors_total"), 0);
  EXPECT_GE(metric("uwb_mqtt_queue_depth"), 0);
  broker.Stop();
  // As soon as the publisher has noticed: the gauge follows its state, not the stats interval.
  EXPECT_TRUE(Eventually([&] { return !server->mqtt()->stats().connected(); }));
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
  ASSERT_TRUE(sub.WaitFor([](auto m) { return !m.empty(); }, kBound));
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
  ASSERT_TRUE(
      sub.WaitFor([&](auto m) { return m.back().payload.find(id) != std::string::npos; }, kBound))
      << sub.Messages().back().payload;
  const std::string json = sub.Messages().back().payload;
  EXPECT_NE(json.find("\"method\":\"best\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"devices\":2"), std::string::npos) << json;
  EXPECT_NE(json.find("\"verdict\":\"good\""), std::string::npos) << json;
}

TEST(MqttFeedTest, ZoneEventsAreQueuedInOrderNeverCoalescedAndSurviveAnOutage) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_zones");
  // Zone events are not retained: only a subscription live when they are delivered sees them.
  // Across the outage that is a persistent session which the broker saves at its stop and
  // restores at its start, so it holds what the publisher sends whether the subscriber or the
  // publisher reconnects first. (The broker may drop root: it needs to write that folder.)
  const std::filesystem::path saved = dir.path() / "persistence";
  std::filesystem::create_directories(saved);
  std::filesystem::permissions(dir.path(), std::filesystem::perms::others_exec,
                               std::filesystem::perm_options::add);
  std::filesystem::permissions(saved, std::filesystem::perms::all);
  test::Broker broker(dir.path(), "broker",
                      "persistence true\npersistence_location " + saved.string() + "/\n");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  auto server = test::StartServer(dir, Publishing(broker, "hall"));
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
  ASSERT_TRUE(sub.WaitSubscribed()) << sub.Messages().size();
  ASSERT_TRUE(mqtt->PublishZoneEvent("dock", event("T0", "enter")).ok());
  ASSERT_TRUE(sub.WaitFor([](auto m) { return m.size() == 1; }, kBound));
  EXPECT_EQ(sub.Messages()[0].topic, "uwb/hall/zones/dock/events");
  EXPECT_NE(sub.Messages()[0].payload.find(R"("event":"enter")"), std::string::npos);
  EXPECT_NE(sub.Messages()[0].payload.find(R"("tag_id":"T0")"), std::string::npos);
  // Subscribed after that event was delivered: only the ones below are for it.
  test::Subscriber after(dir.path(), "zones2", broker.port(), "uwb/hall/zones/+/events",
                         /*persistent=*/true);
  ASSERT_TRUE(after.WaitSubscribed());
  // Broker away, and the publisher knows it: events wait in the outbox (the same tag and zone
  // three times: all kept).
  broker.Stop();
  ASSERT_TRUE(Eventually([&] { return !mqtt->stats().connected(); }));
  for (const char* kind : {"exit", "enter", "exit"}) {
    ASSERT_TRUE(mqtt->PublishZoneEvent("dock", event("T0", kind)).ok());
  }
  EXPECT_GE(mqtt->stats().queue_depth(), 3);
  ASSERT_TRUE(broker.Start()) << broker.Log();
  // The publisher reconnects and sends them; the broker delivers them to the saved session.
  ASSERT_TRUE(after.WaitFor([](auto m) { return m.size() >= 3; }, kBound))
      << after.Messages().size() << " events after the outage\n"
      << broker.Log();
  ASSERT_TRUE(after.WaitSubscribed());  // anything more the broker had for it is in too
  ASSERT_EQ(after.Messages().size(), 3u);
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
  ASSERT_TRUE(server.WaitForLog("event=mqtt.connected", kBound)) << server.Log();
  ASSERT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/dock/server/status", "online"); }, kBound));
  EXPECT_EQ(server.Stop(SIGKILL), 128 + SIGKILL);
  // The broker sends the will when it sees the connection end (at once: the socket closes).
  ASSERT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/dock/server/status", "offline"); }, kBound))
      << "no last will after SIGKILL";
  // Retained: a later subscriber learns it too.
  test::Subscriber late(dir.path(), "late", broker.port(), "uwb/dock/server/status");
  ASSERT_TRUE(
      late.WaitFor([](auto m) { return Has(m, "uwb/dock/server/status", "offline"); }, kBound));
}

TEST(MqttFeedTest, BrokerOutageNeverStallsIngestAndTheLatestPositionsArriveAfter) {
  SKIP_WITHOUT_MOSQUITTO();
  test::TempDir dir("mqtt_outage");
  test::Broker broker(dir.path(), "broker");
  ASSERT_TRUE(broker.Start()) << broker.Log();
  TrackerClock clock;
  ServerConfig config = Publishing(broker, "hall", &clock);
  config.mqtt->queue_capacity = 16;  // the outage fills it: latest-wins sheds the rest
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const sim::Simulation walk = sim::SimulateSite(Walk(2, 4), {}, {}, 8);
  RegisterAnchors(server->store(), walk);
  server->tracker().Invalidate();  // reads the anchors before the first sample
  const auto gateway = test::ConnectionTo(*server, test::kGatewayToken);
  const size_t half = walk.samples.size() / 2;
  auto timed_ingest = [&](size_t from, size_t to) {
    const auto started = std::chrono::steady_clock::now();
    Ingest(gateway, "gw", {walk.samples.begin() + from, walk.samples.begin() + to});
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  };
  const double up_s = timed_ingest(0, half);
  SettledFixes(*server, clock, {"T0", "T1"});
  EXPECT_EQ(server->mqtt()->stats().connects(), 1);

  broker.Stop();  // persistence off: everything it retained is gone with it
  // The second half's fixes come once the publisher knows: they all meet the outbox.
  ASSERT_TRUE(Eventually([&] { return !server->mqtt()->stats().connected(); }));
  const double ingest_s = timed_ingest(half, walk.samples.size());
  const auto stored = SettledFixes(*server, clock, {"T0", "T1"});
  // Positions went on while the broker was away; the full outbox shed superseded locations.
  const v1::MqttPublisherStats away = server->mqtt()->stats();
  std::printf(
      "halves ingested in %.3f s with the broker up, %.3f s with it down; outbox %lld, "
      "overwritten %lld\n",
      up_s, ingest_s, static_cast<long long>(away.queue_depth()),
      static_cast<long long>(away.locations_overwritten()));
  // Ingest returned with the broker down, so it never waited for the broker; the two times are
  // printed, not compared (a wall-clock bound would depend on the machine's load).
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
      kBound))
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
  test::ServerProcess wrong(
      {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", (dir.path() / "a.db").string(),
       "--mqtt-url", broker.url(), "--mqtt-site", "a", "--mqtt-username", "site-a",
       "--mqtt-password-file", write("wrong", "wrong-password\n")},
      dir.path() / "wrong.log");
  ASSERT_TRUE(wrong.WaitForLog("event=mqtt.connect_refused", kBound)) << wrong.Log();
  const auto lines = test::LinesWith(wrong.Log(), {"mqtt.connect_refused", "level=error"});
  ASSERT_FALSE(lines.empty()) << wrong.Log();
  EXPECT_NE(lines[0].find("not authorised"), std::string::npos) << lines[0];
  EXPECT_NE(lines[0].find("--mqtt-password-file"), std::string::npos) << lines[0];
  // Still serving: a gateway's samples are stored and acknowledged. (The publisher starts
  // before the listener: the refusal can come first.)
  ASSERT_TRUE(wrong.WaitForLog("event=server.started", kBound)) << wrong.Log();
  std::smatch port;
  const std::string started = test::LinesWith(wrong.Log(), {"event=server.started"}).at(0);
  ASSERT_TRUE(std::regex_search(started, port, std::regex(" port=([0-9]+)"))) << started;
  const sim::Simulation walk = sim::SimulateSite(Walk(1, 1), {}, {}, 9);
  client::Connection c;
  c.server = "127.0.0.1:" + port[1].str();
  Ingest(c, "gw", walk.samples);
  EXPECT_FALSE(wrong.WaitExit(milliseconds(500)).has_value()) << wrong.Log();
  // The same broker takes the right password: the refusal was about the credentials.
  test::ServerProcess right(
      {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", (dir.path() / "b.db").string(),
       "--mqtt-url", broker.url(), "--mqtt-site", "b", "--mqtt-username", "site-a",
       "--mqtt-password-file", write("right", "right-password\n")},
      dir.path() / "right.log");
  EXPECT_TRUE(right.WaitForLog("event=mqtt.connected", kBound)) << right.Log();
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
  // What a site publishes before its bridge is up is not forwarded, so a probe goes through
  // each until one arrives (the subscription is live then too).
  for (const test::Broker* site : {&site_a, &site_b}) {
    const std::string topic = site == &site_a ? "uwb/a/probe" : "uwb/b/probe";
    ASSERT_TRUE(sub.WaitReaches(site->port(), topic))
        << "bridge of " << topic << " did not connect";
  }

  test::TempDir dir_a("mqtt_bridge_a"), dir_b("mqtt_bridge_b");
  TrackerClock clock_a, clock_b;
  auto server_a = test::StartServer(dir_a, Publishing(site_a, "a", &clock_a));
  auto server_b = test::StartServer(dir_b, Publishing(site_b, "b", &clock_b));
  ASSERT_NE(server_a, nullptr);
  ASSERT_NE(server_b, nullptr);
  const sim::Simulation walk_a = sim::SimulateSite(Walk(2, 2), {}, {}, 10);
  const sim::Simulation walk_b = sim::SimulateSite(Walk(2, 2), {}, {}, 11);
  RegisterAnchors(server_a->store(), walk_a);
  RegisterAnchors(server_b->store(), walk_b);
  server_a->tracker().Invalidate();  // read the anchors before the first sample
  server_b->tracker().Invalidate();
  std::thread ingest_b(
      [&] { Ingest(test::ConnectionTo(*server_b, test::kGatewayToken), "gw-b", walk_b.samples); });
  Ingest(test::ConnectionTo(*server_a, test::kGatewayToken), "gw-a", walk_a.samples);
  ingest_b.join();
  const auto stored_a = SettledFixes(*server_a, clock_a, {"T0", "T1"});
  const auto stored_b = SettledFixes(*server_b, clock_b, {"T0", "T1"});
  ASSERT_EQ(stored_a.size(), 2u);
  ASSERT_EQ(stored_b.size(), 2u);
  ASSERT_TRUE(sub.WaitFor(
      [&](auto m) {
        for (const char* tag : {"T0", "T1"}) {
          if (Latest(m, std::string("uwb/a/tags/") + tag + "/location") !=
                  stored_a.at(tag).back() ||
              Latest(m, std::string("uwb/b/tags/") + tag + "/location") !=
                  stored_b.at(tag).back()) {
            return false;
          }
        }
        return Has(m, "uwb/a/server/status", "online") && Has(m, "uwb/b/server/status", "online");
      },
      kBound))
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
    EXPECT_EQ(server.WaitExit(kBound), 2) << c.expected << "\n" << server.Log();
    EXPECT_NE(server.Log().find(c.expected), std::string::npos) << server.Log();
  }
  // Read from the environment, the variable is named.
  setenv("UWB_MQTT_QOS", "7", 1);
  test::ServerProcess server(
      {"--insecure-no-auth", "--db", (dir.path() / "uwb.db").string(), "--mqtt-url", "mqtt://h"},
      dir.path() / "env.log");
  EXPECT_EQ(server.WaitExit(kBound), 2);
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
  ASSERT_TRUE(lonely.WaitForLog("event=mqtt.connect_failed", kBound)) << lonely.Log();
  ASSERT_TRUE(lonely.WaitForLog("event=server.started", kBound)) << lonely.Log();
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
  ASSERT_TRUE(server.WaitForLog("event=mqtt.connected", kBound)) << server.Log();
  ASSERT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/site/server/status", "online"); }, kBound));
  EXPECT_EQ(server.Stop(SIGTERM), 0) << server.Log();
  // A clean stop sends no will: the server says offline itself before disconnecting.
  EXPECT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/site/server/status", "offline"); }, kBound));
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
  ASSERT_TRUE(with_cert.WaitForLog("event=mqtt.connected", kBound))
      << with_cert.Log() << broker.Log();
  EXPECT_TRUE(
      sub.WaitFor([](auto m) { return Has(m, "uwb/tls/server/status", "online"); }, kBound));
  test::ServerProcess without_cert(
      {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", d + "/b.db", "--mqtt-url", url,
       "--mqtt-site", "nocert", "--mqtt-tls-ca", d + "/ca.crt"},
      dir.path() / "without.log");
  ASSERT_TRUE(without_cert.WaitForLog("event=server.started", kBound)) << without_cert.Log();
  // Its first attempt is refused: the failure is logged, and it has not connected before it.
  EXPECT_TRUE(without_cert.WaitForLog("event=mqtt.connect_failed", kBound)) << without_cert.Log();
  EXPECT_TRUE(test::LinesWith(without_cert.Log(), {"event=mqtt.connected"}).empty())
      << without_cert.Log();
  EXPECT_FALSE(without_cert.WaitExit(milliseconds(0)).has_value()) << "it keeps serving";
}

}  // namespace
}  // namespace uwb
