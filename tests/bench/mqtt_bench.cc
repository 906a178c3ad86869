// The MQTT feed under load: N tags at 10 Hz (default 1000) positioned by an in-process
// uwb-server and published to a real Mosquitto broker on loopback, received by a subscriber in
// this process (libmosquitto).
//  1. Paced: the samples replayed in real time, cut into 10 ms chunks, each sent and flushed
//     (acknowledged = committed). Per fix, the latency from the moment the last sample of its
//     epoch was sent to its arrival at the subscriber: an upper bound of commit ->
//     subscriber (it includes the gRPC send and the commit; the chunk ack times are printed
//     too). Also the achieved ingest rate against the target.
//  2. Unpaced: the same samples ingested as fast as they go, once without and once with MQTT
//     (fresh databases), and the ratio of the two rates.
//   usage: mqtt_bench [--tags 1000] [--seconds 10] [--anchors 5] [--qos 0]
//   (--qos: of the location messages, --mqtt-location-qos)
#include <mosquitto.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>

#include "absl/strings/numbers.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "proto/json.h"
#include "server/mqtt/payloads.h"
#include "tests/bench/bench_util.h"
#include "tests/bench/epoch_latency.h"
#include "tests/bench/live_site.h"
#include "tests/mqtt/broker.h"
#include "tests/mqtt/site_support.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

using bench::Clock;
constexpr int64_t kEpochNs = 50'000'000;  // the tracker's epoch window (TrackerOptions)
constexpr int64_t kChunkNs = 10'000'000;

struct Params {
  int tags = 1000;
  double seconds = 10;
  int anchors = 5;
  int qos = 0;
};
int g_qos = 0;

std::string Key(const std::string& tag, int64_t time_ns) {
  return tag + "@" + std::to_string(time_ns);
}

sim::Simulation Simulate(const Params& p) {
  sim::SiteParams site;
  site.anchors = p.anchors;
  site.tags = p.tags;
  site.anchor_samples_min = site.anchor_samples_max = 0;
  site.duration_s = p.seconds;
  return bench::TenHzSite(site, 3);
}

struct Receiver {
  std::mutex mu;
  std::unordered_map<std::string, Clock::time_point> arrived;
  std::atomic<int64_t> messages{0};
  static void OnMessage(mosquitto*, void* self, const mosquitto_message* m) {
    auto* r = static_cast<Receiver*>(self);
    const auto now = Clock::now();
    const std::string payload(static_cast<const char*>(m->payload), m->payloadlen);
    auto field = [&](const char* name) {
      const size_t at = payload.find(name);
      if (at == std::string::npos) return std::string();
      const size_t start = at + std::strlen(name);
      return payload.substr(start, payload.find('"', start) - start);
    };
    const std::string tag = field("\"tag_id\":\"");
    int64_t time_ns = 0;
    if (!absl::SimpleAtoi(field("\"time_unix_ns\":\""), &time_ns)) return;
    ++r->messages;
    std::lock_guard lock(r->mu);
    r->arrived.try_emplace(Key(tag, time_ns), now);
  }
};

ServerConfig Config(const test::Broker* broker) {
  ServerConfig c;
  c.store.durability = storage::Durability::kNormal;
  if (broker != nullptr) {
    mqtt::MqttOptions& m = c.mqtt.emplace();
    m.broker = {"127.0.0.1", broker->port(), false};
    m.site = "bench";
    m.location_qos = g_qos;
  }
  return c;
}

void Register(UwbServer& server, const sim::Simulation& s) {
  if (absl::Status st = test::RegisterAnchors(server.store(), s); !st.ok()) {
    std::fprintf(stderr, "%s\n", std::string(st.message()).c_str());
    std::exit(1);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));  // the tracker re-reads
}

// CPU seconds (user + system) a process has used so far: this one, or the broker.
double CpuSeconds(pid_t pid) {
  std::FILE* f = std::fopen(("/proc/" + std::to_string(pid) + "/stat").c_str(), "r");
  if (f == nullptr) return 0;
  char buffer[1024] = {0};
  const size_t n = std::fread(buffer, 1, sizeof buffer - 1, f);
  std::fclose(f);
  // Fields after the command's closing parenthesis; utime and stime are the 12th and 13th.
  const char* rest = std::strrchr(buffer, ')');
  if (rest == nullptr || n == 0) return 0;
  unsigned long utime = 0, stime = 0;
  std::sscanf(rest + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %lu %lu", &utime, &stime);
  return static_cast<double>(utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

struct Paced {
  double rate = 0;  // samples/s achieved
  std::vector<double> ack_ms;
  std::vector<Clock::time_point> sent;  // by chunk
  v1::MqttPublisherStats stats;
  int64_t fixes = 0;                           // stored by the tracker
  double process_cpu_s = 0, broker_cpu_s = 0;  // during the run
};

// The samples in real time, 10 ms chunks each sent and flushed (acknowledged).
Paced RunPaced(const test::Broker* broker, const sim::Simulation& sim,
               const std::vector<size_t>& chunk_of) {
  const std::vector<RangingSample>& samples = sim.samples;
  Paced out;
  test::TempDir db(broker ? "mqtt_bench_paced_on" : "mqtt_bench_paced_off");
  auto server = test::StartServer(db, Config(broker));
  Register(*server, sim);
  client::GatewayOptions options;
  options.gateway_id = "gw";
  client::GatewayStream stream(test::ConnectionTo(*server, ""), options);
  const double cpu0 = CpuSeconds(getpid()), broker0 = broker ? CpuSeconds(broker->pid()) : 0;
  const auto start = Clock::now();
  size_t i = 0;
  while (i < samples.size()) {
    const size_t chunk = chunk_of[i];
    std::this_thread::sleep_until(start + std::chrono::nanoseconds(chunk * kChunkNs));
    const auto t_send = Clock::now();
    while (out.sent.size() <= chunk) out.sent.push_back(t_send);
    for (; i < samples.size() && chunk_of[i] == chunk; ++i) (void)stream.Add(samples[i]);
    (void)stream.Flush();
    out.ack_ms.push_back(bench::Seconds(Clock::now() - t_send) * 1e3);
  }
  out.rate = static_cast<double>(samples.size()) / bench::SecondsSince(start);
  (void)stream.Close();
  std::this_thread::sleep_for(std::chrono::seconds(2));  // last epochs, last messages
  out.process_cpu_s = CpuSeconds(getpid()) - cpu0;
  out.broker_cpu_s = broker ? CpuSeconds(broker->pid()) - broker0 : 0;
  if (server->mqtt() != nullptr) out.stats = server->mqtt()->stats();
  for (const sim::TruthDevice& d : sim.truth.devices) {
    if (d.is_anchor) continue;
    if (auto track = server->store().positions().Track(d.id); track.ok()) {
      out.fixes += static_cast<int64_t>(track->size());
    }
  }
  server->Shutdown(std::chrono::system_clock::now());
  return out;
}

// Unpaced: samples/s until everything is acknowledged.
double IngestRate(UwbServer& server, const std::vector<RangingSample>& samples) {
  client::GatewayOptions options;
  options.gateway_id = "gw";
  client::GatewayStream stream(test::ConnectionTo(server, ""), options);
  const auto start = Clock::now();
  for (const RangingSample& s : samples) (void)stream.Add(s);
  (void)stream.Close();
  return static_cast<double>(samples.size()) / bench::SecondsSince(start);
}

int Main(int argc, char** argv) {
  Params p;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--tags") p.tags = std::atoi(argv[i + 1]);
    if (flag == "--seconds") p.seconds = std::atof(argv[i + 1]);
    if (flag == "--anchors") p.anchors = std::atoi(argv[i + 1]);
    if (flag == "--qos") g_qos = p.qos = std::atoi(argv[i + 1]);
  }
  if (test::MosquittoBinary().empty()) {
    std::fprintf(stderr, "mqtt_bench: mosquitto is not installed\n");
    return 1;
  }
  {
    // The payload's cost alone: protobuf's JSON mapping of one location.
    PositionFix fix;
    fix.tag = "T123";
    fix.time_ns = 1767225600123456789;
    fix.x_m = 12.345678;
    fix.anchors_used = 5;
    fix.quality = "good";
    fix.horizontal_sigma_m = 0.021;
    constexpr int kJson = 20000;
    size_t bytes = 0;
    const auto json_start = Clock::now();
    for (int k = 0; k < kJson; ++k) {
      bytes += proto_json::Print(mqtt::LocationMessage("bench", fix))->size();
    }
    std::printf("location payload: %.1f us per message (protobuf JSON mapping), %zu bytes\n",
                bench::SecondsSince(json_start) * 1e6 / kJson, bytes / kJson);
  }
  const auto sim_start = Clock::now();
  const sim::Simulation sim = Simulate(p);
  const std::vector<RangingSample>& samples = sim.samples;
  const double span_s =
      static_cast<double>(*samples.back().time_ns - *samples.front().time_ns) * 1e-9;
  std::printf("%d tags, %d anchors, QoS %d, %.1f s: %zu samples (%.0f/s), simulated in %.1f s\n",
              p.tags, p.anchors, p.qos, span_s, samples.size(),
              static_cast<double>(samples.size()) / span_s, bench::SecondsSince(sim_start));

  // Which chunk each sample is sent in; latency counts from that chunk's send (epoch_latency.h).
  std::vector<size_t> chunk_of(samples.size());
  const int64_t t0 = *samples.front().time_ns;
  for (size_t i = 0; i < samples.size(); ++i) {
    chunk_of[i] = static_cast<size_t>((*samples[i].time_ns - t0) / kChunkNs);
  }
  const bench::EpochSamples epochs(samples, kEpochNs);

  test::TempDir dir("mqtt_bench");
  test::Broker broker(dir.path(), "broker", "max_queued_messages 100000\n");
  if (!broker.Start()) {
    std::fprintf(stderr, "broker did not start: %s\n", broker.Log().c_str());
    return 1;
  }
  mosquitto_lib_init();
  Receiver receiver;
  mosquitto* sub = mosquitto_new("bench-sub", true, &receiver);
  mosquitto_message_callback_set(sub, &Receiver::OnMessage);
  mosquitto_connect(sub, "127.0.0.1", broker.port(), 30);
  mosquitto_subscribe(sub, nullptr, "uwb/bench/tags/+/location", 1);
  mosquitto_loop_start(sub);

  // 1. Paced, without and then with MQTT.
  const Paced off = RunPaced(nullptr, sim, chunk_of);
  const Paced on = RunPaced(&broker, sim, chunk_of);
  const std::vector<Clock::time_point>& sent = on.sent;
  const v1::MqttPublisherStats& paced_stats = on.stats;
  const int64_t fixes = paced_stats.locations_queued();
  size_t fixes_arrived = 0;
  std::vector<double> latency_ms;
  {
    std::lock_guard lock(receiver.mu);
    bench::Arrivals arrivals;
    for (const auto& [key, at] : receiver.arrived) {
      const size_t sep = key.rfind('@');
      arrivals[key.substr(0, sep)].emplace_back(std::stoll(key.substr(sep + 1)), at);
      ++fixes_arrived;
    }
    size_t matched = 0;
    latency_ms = epochs.LatenciesMs(
        std::move(arrivals),
        [&](size_t i) -> std::optional<Clock::time_point> {
          if (chunk_of[i] >= sent.size()) return std::nullopt;
          return sent[chunk_of[i]];
        },
        &matched);
  }
  const double target_rate = static_cast<double>(samples.size()) / span_s;
  for (const Paced* run : {&off, &on}) {
    std::printf(
        "paced, MQTT %s: ingest %.0f samples/s (target %.0f, %.2fx); chunk ack p50 %.1f ms p99 "
        "%.1f ms; %lld fixes stored; CPU: this process (server + client + subscriber) %.1f s, "
        "broker %.1f s\n",
        run == &off ? "off" : "on", run->rate, target_rate, run->rate / target_rate,
        bench::Percentile(run->ack_ms, 0.5), bench::Percentile(run->ack_ms, 0.99),
        static_cast<long long>(run->fixes), run->process_cpu_s, run->broker_cpu_s);
  }
  std::printf("paced: ingest rate with / without MQTT %.3fx\n", on.rate / off.rate);
  std::printf(
      "paced: %lld fixes queued for MQTT, %lld messages published, %lld overwritten (latest "
      "wins), %lld dropped, %lld missed; %zu of the %zu fixes that arrived at the "
      "subscriber matched to their epoch's last sample\n",
      static_cast<long long>(fixes), static_cast<long long>(paced_stats.messages_published()),
      static_cast<long long>(paced_stats.locations_overwritten()),
      static_cast<long long>(paced_stats.locations_dropped()),
      static_cast<long long>(paced_stats.locations_missed()), latency_ms.size(), fixes_arrived);
  std::printf(
      "paced: send of the epoch's last sample -> subscriber: p50 %.1f ms, p99 %.1f ms, "
      "max %.1f ms\n",
      bench::Percentile(latency_ms, 0.5), bench::Percentile(latency_ms, 0.99),
      bench::Percentile(latency_ms, 1.0));

  // 2. Unpaced, without and with MQTT, best of two interleaved runs each.
  double without = 0, with = 0;
  for (int rep = 0; rep < 2; ++rep) {
    {
      test::TempDir db("mqtt_bench_off");
      auto server = test::StartServer(db, Config(nullptr));
      Register(*server, sim);
      without = std::max(without, IngestRate(*server, samples));
    }
    {
      test::TempDir db("mqtt_bench_on");
      auto server = test::StartServer(db, Config(&broker));
      Register(*server, sim);
      with = std::max(with, IngestRate(*server, samples));
    }
  }
  std::printf("unpaced ingest: without MQTT %.0f samples/s, with MQTT %.0f samples/s: %.3fx\n",
              without, with, with / without);
  mosquitto_loop_stop(sub, true);
  mosquitto_destroy(sub);
  broker.Stop();
  return 0;
}

}  // namespace
}  // namespace uwb

int main(int argc, char** argv) { return uwb::Main(argc, argv); }
