// Push feed benchmark: N SSE clients of the HTTP listener and T simulated tags ranging with 8
// anchors, against an in-process uwb-server (real SQLite in a temp folder, gRPC ingest).
//   1. ingest rate, as fast as one gateway stream goes, without feed clients (baseline), then
//      the same amount again with N clients connected: the ratio says whether feeds slow ingest;
//   2. ingest paced in real time (T tags at 10 Hz) with N clients: latency to a client's
//      receipt from the commit (the ack of its batch) of the fix's epoch's last sample, from
//      that sample's send (an upper bound, tests/bench/epoch_latency.h) and from the tracker
//      publishing the fix (p50/p99/max), and what clients skipped.
// All N clients read the whole feed; K of them (--timed-clients, 10) also parse and time every
// fix. Parsing a million items a second in 100 threads here would take the cores the server
// needs (a browser parses on its own machine); every client is served by the same fan-out, so K
// of them show its latency.
// The untimed clients' threads run at nice --client-nice (19): they stand in for browsers on
// other machines, and at nice 0 their reading (900 k items a second) would take the CPU that the
// server being measured needs; the timed ones run at nice 0 (their arrival times are the
// measurement); `--client-nice 0` makes all compete equally.
// Usage: feed_bench [--clients N] [--tags T] [--seconds S] [--timed-clients K] [--client-nice P].
// Not a CTest test.
#include <pthread.h>
#include <sys/resource.h>
#include <sys/syscall.h>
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
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "httplib.h"
#include "server/uwb_server.h"
#include "tests/bench/bench_util.h"
#include "tests/bench/epoch_latency.h"
#include "tests/bench/live_site.h"

namespace uwb {
namespace {

using bench::Clock;

constexpr int64_t kEpochNs = 50'000'000;  // the tracker's epoch window (TrackerOptions)

struct Args {
  int clients = 100;
  int tags = 200;
  double seconds = 5;
  int timed_clients = 10;
  int client_nice = 19;
};

Args Parse(int argc, char** argv) {
  Args a;
  for (int k = 1; k + 1 < argc; k += 2) {
    if (!std::strcmp(argv[k], "--clients")) a.clients = std::atoi(argv[k + 1]);
    if (!std::strcmp(argv[k], "--tags")) a.tags = std::atoi(argv[k + 1]);
    if (!std::strcmp(argv[k], "--seconds")) a.seconds = std::atof(argv[k + 1]);
    if (!std::strcmp(argv[k], "--timed-clients")) a.timed_clients = std::atoi(argv[k + 1]);
    if (!std::strcmp(argv[k], "--client-nice")) a.client_nice = std::atoi(argv[k + 1]);
  }
  return a;
}

sim::Simulation Walk(const Args& a, uint64_t seed, int64_t shift_ns) {
  sim::SiteParams site;
  site.anchors = 8;
  site.tags = a.tags;
  site.three_d = true;
  site.anchor_samples_min = site.anchor_samples_max = 0;
  site.duration_s = a.seconds;
  sim::Simulation s = bench::TenHzSite(site, seed);
  for (RangingSample& r : s.samples) r.time_ns = *r.time_ns + shift_ns;  // later than the last
  return s;
}

// Registers a run's devices (each seed lays out its own anchors and draws its own delays) and
// has the tracker read them before the run's first sample.
bool Register(UwbServer& server, const sim::Simulation& run) {
  for (const sim::TruthDevice& d : run.truth.devices) {
    Device device;
    device.id = d.id;
    device.role = d.is_anchor ? DeviceRole::kAnchor : DeviceRole::kTag;
    device.antenna_delay_ticks = d.delay_ticks;
    if (d.position_m) {
      device.position = Position3{d.position_m->x(), d.position_m->y(), d.position_m->z()};
    }
    if (!server.store().fleet().UpsertDevice(device).ok()) return false;
  }
  server.tracker().Invalidate();
  return true;
}

client::Connection To(const UwbServer& server) {
  client::Connection c;
  c.server = absl::StrCat("127.0.0.1:", server.port());
  return c;
}

// When each sample was handed to the stream and when its batch's commit was acknowledged.
struct Timeline {
  std::vector<Clock::time_point> sent, acked;
};

// Streams every sample; `paced`: each at its simulated time from now. Returns samples/s;
// `timeline` (when given) gets each sample's send and ack times.
double Ingest(const UwbServer& server, const std::vector<RangingSample>& samples, bool paced,
              const std::string& gateway, Timeline* timeline = nullptr) {
  client::GatewayOptions options;
  options.gateway_id = gateway;        // one per run: each run's seqs start again
  if (paced) options.batch_size = 50;  // a batch every few ms, as a live gateway sends
  if (timeline != nullptr) {
    timeline->sent.reserve(samples.size());
    timeline->acked.assign(samples.size(), Clock::time_point{});
    options.on_acked = [acked = &timeline->acked](const std::vector<int64_t>& indexes) {
      const auto now = Clock::now();
      for (int64_t i : indexes) (*acked)[static_cast<size_t>(i)] = now;
    };
  }
  client::GatewayStream stream(To(server), options);
  const auto start = Clock::now();
  const int64_t t0 = *samples.front().time_ns;
  for (const RangingSample& s : samples) {
    // Sleeps only when ahead by a millisecond: one sleep per sample would cost more than the
    // samples' spacing.
    const auto due = start + std::chrono::nanoseconds(*s.time_ns - t0);
    if (paced && due > Clock::now() + std::chrono::milliseconds(1))
      std::this_thread::sleep_until(due);
    if (timeline != nullptr) timeline->sent.push_back(Clock::now());
    if (!stream.Add(s, static_cast<int64_t>(&s - samples.data())).ok()) break;
  }
  if (absl::Status st = stream.Close(); !st.ok()) {
    std::fprintf(stderr, "ingest failed: %s\n", std::string(st.message()).c_str());
  }
  return static_cast<double>(samples.size()) / bench::SecondsSince(start);
}

// One SSE client. Timed: notes when each fix (tag, time_ns) arrived; otherwise it only reads
// the events and counts what the server said it skipped.
class Client {
 public:
  Client(int port, bool timed, int nice) : timed_(timed), http_("127.0.0.1", port) {
    http_.set_read_timeout(std::chrono::seconds(60));
    thread_ = std::thread([this, nice] {
      // Linux schedules threads one by one: this thread's priority alone.
      if (nice != 0) setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), nice);
      pthread_setname_np(pthread_self(), timed_ ? "bench-timed" : "bench-client");
      http_.Get("/api/v1/feed", [this](const char* data, size_t size) {
        Feed(data, size, Clock::now());
        return !stop_;
      });
    });
  }
  void Stop() {
    stop_ = true;
    http_.stop();
    thread_.join();
  }
  struct Arrival {
    std::string tag;
    int64_t time_ns;
    Clock::time_point at;
  };
  std::vector<Arrival> arrivals;  // read once Stop() returned
  std::atomic<int64_t> skipped{0};
  std::atomic<int64_t> bytes{0};  // of the SSE stream, headers excluded
  std::atomic<bool> subscribed{false};
  std::atomic<bool> recording{false};  // arrivals are kept only while set

 private:
  void Feed(const char* data, size_t size, Clock::time_point now) {
    bytes += static_cast<int64_t>(size);
    partial_.append(data, size);
    size_t begin = 0, end;
    while ((end = partial_.find("\n\n", begin)) != std::string::npos) {
      const std::string_view event(partial_.data() + begin, end - begin);
      begin = end + 2;
      if (event.starts_with("event: subscribed")) subscribed = true;
      if (event.starts_with("event: skipped")) {
        skipped += std::atoll(event.data() + event.rfind("\"skipped\":") + 10);
      }
      if (!timed_ || !recording || !event.starts_with("event: message")) continue;
      // Items print tag_id then time_ns (protobuf's JSON follows field numbers).
      for (size_t at = 0; (at = event.find("{\"tag_id\":\"", at)) != std::string::npos;) {
        const size_t tag_end = event.find('"', at + 11);
        const size_t time_at = event.find("\"time_ns\":\"", tag_end) + 11;
        arrivals.push_back({std::string(event.substr(at + 11, tag_end - at - 11)),
                            std::atoll(event.data() + time_at), now});
        at = time_at;
      }
    }
    partial_.erase(0, begin);
  }
  const bool timed_;
  httplib::Client http_;
  std::string partial_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

int Main(int argc, char** argv) {
  const Args args = Parse(argc, argv);
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / absl::StrCat("feed_bench_", getpid());
  std::filesystem::create_directories(dir);
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.store.path = (dir / "uwb.db").string();
  config.http.listen = "127.0.0.1:0";
  config.http.feed.max_clients = args.clients;
  absl::StatusOr<std::unique_ptr<UwbServer>> started = UwbServer::Start(config);
  if (!started.ok()) {
    std::fprintf(stderr, "%s\n", std::string(started.status().message()).c_str());
    return 1;
  }
  UwbServer& server = **started;
  const int64_t span_ns = static_cast<int64_t>(args.seconds * 1e9) + 1'000'000'000;
  const sim::Simulation base = Walk(args, 1, 2 * span_ns);
  // Fix publish times, seen directly on the tracker.
  std::mutex published_mu;
  std::unordered_map<std::string, Clock::time_point> published;
  std::atomic<bool> stop_reference{false};
  std::thread reference([&] {
    uint64_t cursor = UINT64_MAX;
    server.tracker().WaitForFixes(&cursor, std::chrono::milliseconds(0));
    while (!stop_reference) {
      auto fixes = server.tracker().WaitForFixes(&cursor, std::chrono::milliseconds(100));
      const auto now = Clock::now();
      std::lock_guard lock(published_mu);
      for (const auto& f : fixes) published.emplace(absl::StrCat(f.tag, "@", f.time_ns), now);
    }
  });

  std::printf(
      "feed_bench: %d feed clients (untimed at nice %d), %d tags x 8 anchors, %.0f s of 10 Hz "
      "ranging "
      "(%zu samples a run)\n",
      args.clients, args.client_nice, args.tags, args.seconds, base.samples.size());
  const auto began = Clock::now();
  auto phase = [&](const char* what) {
    std::fprintf(stderr, "[%6.1f s] %s\n", bench::SecondsSince(began), what);
  };
  // The latency run comes first: each tag's clock is anchored by its first exchange, so only
  // in the server's first run are the fixes' times those of their epochs' samples.
  std::vector<std::unique_ptr<Client>> clients;
  for (int k = 0; k < args.clients; ++k) {
    clients.push_back(std::make_unique<Client>(server.http_port(), k < args.timed_clients,
                                               k < args.timed_clients ? 0 : args.client_nice));
  }
  for (int k = 0; k < 1000 && !std::all_of(clients.begin(), clients.end(),
                                           [](const auto& c) { return c->subscribed.load(); });
       ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  phase("clients subscribed");
  const int64_t bytes_before = clients.front()->bytes;
  for (auto& c : clients) c->recording = true;
  const sim::Simulation live = Walk(args, 3, 0);
  if (!Register(server, live)) return 1;
  const double offered =
      static_cast<double>(live.samples.size()) /
      (static_cast<double>(*live.samples.back().time_ns - *live.samples.front().time_ns) * 1e-9);
  Timeline live_times;
  const live::TrackerStats before_paced = server.tracker().stats();
  const double paced = Ingest(server, live.samples, true, "gw-3", &live_times);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const live::TrackerStats after_paced = server.tracker().stats();
  for (auto& c : clients) c->recording = false;
  const int64_t paced_bytes = clients.front()->bytes - bytes_before;
  phase("paced ingest done");
  int64_t skipped = 0;
  for (auto& c : clients) skipped += c->skipped;
  const sim::Simulation fast = Walk(args, 2, span_ns);
  if (!Register(server, fast)) return 1;
  const double with_feed = Ingest(server, fast.samples, false, "gw-2");
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  phase("ingest with the feed done");
  int64_t skipped_fast = -skipped;
  for (auto& c : clients) {
    c->Stop();
    skipped_fast += c->skipped;
  }
  phase("clients closed");
  // Without clients: unpaced before and after a paced run (the ratio uses the mean of both).
  if (!Register(server, base)) return 1;
  const double alone_before = Ingest(server, base.samples, false, "gw-1");
  const sim::Simulation paced_run = Walk(args, 5, 3 * span_ns);
  if (!Register(server, paced_run)) return 1;
  const double paced_alone = Ingest(server, paced_run.samples, true, "gw-5");
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const sim::Simulation after = Walk(args, 4, 4 * span_ns);
  if (!Register(server, after)) return 1;
  const double alone_after = Ingest(server, after.samples, false, "gw-4");
  const double alone = (alone_before + alone_after) / 2;
  phase("runs without clients done");
  stop_reference = true;
  reference.join();

  std::vector<double> latency_ms;  // tracker publish -> client
  int64_t unmatched = 0;
  bench::Arrivals arrivals;
  for (auto& c : clients) {
    for (const auto& [tag, time_ns, at] : c->arrivals) {
      arrivals[tag].emplace_back(time_ns, at);
      auto it = published.find(absl::StrCat(tag, "@", time_ns));
      if (it == published.end()) {
        ++unmatched;
        continue;
      }
      latency_ms.push_back(std::chrono::duration<double, std::milli>(at - it->second).count());
    }
  }
  // The same arrivals from two moments of each fix's epoch's last sample: its send (an upper
  // bound of commit -> client) and the ack of its batch's commit (what the issue measures).
  auto from = [&](const std::vector<Clock::time_point>& at, size_t* matched,
                  std::vector<double>* first_rounds) {
    return bench::EpochSamples(live.samples, kEpochNs)
        .LatenciesMs(
            arrivals,
            [&](size_t i) -> std::optional<Clock::time_point> {
              if (i >= at.size() || at[i] == Clock::time_point{}) return std::nullopt;
              return at[i];
            },
            matched, first_rounds);
  };
  size_t matched = 0, matched_ack = 0;
  std::vector<double> first_from_send_ms, first_from_commit_ms;
  const std::vector<double> from_send_ms = from(live_times.sent, &matched, &first_from_send_ms);
  const std::vector<double> from_commit_ms =
      from(live_times.acked, &matched_ack, &first_from_commit_ms);
  using bench::Percentile;
  const live::TrackerStats t = server.tracker().stats();
  std::printf("%-44s %10.0f samples/s (%.0f before, %.0f after)\n",
              "ingest, no feed clients (baseline)", alone, alone_before, alone_after);
  std::printf("%-44s %10.0f samples/s  ratio %.3f\n",
              absl::StrCat("ingest, ", args.clients, " feed clients").c_str(), with_feed,
              with_feed / alone);
  std::printf(
      "%-44s %10.0f samples/s (offered %.0f in real time); without clients %.0f: "
      "ratio %.3f\n",
      absl::StrCat("paced ingest, ", args.clients, " feed clients").c_str(), paced, offered,
      paced_alone, paced / paced_alone);
  std::printf("unpaced run with the feed: clients skipped %lld fixes\n",
              static_cast<long long>(skipped_fast));
  std::printf(
      "paced run, %d timed clients: %zu fix deliveries, each fix at its latest client; commit "
      "(ack) of the epoch's last sample -> client p50 %.2f ms, p99 %.2f ms, max %.2f ms (%zu "
      "fixes); send -> client p50 %.2f ms, p99 %.2f ms, max %.2f ms (%zu fixes); each tag's "
      "first round, which waits for its epoch deadline: commit -> client p50 %.2f ms, max %.2f "
      "ms (%zu fixes); tracker publish -> client p50 %.2f ms, p99 %.2f ms, max %.2f ms; all %d "
      "clients skipped %lld, unmatched %lld\n",
      std::min(args.timed_clients, args.clients), latency_ms.size() + unmatched,
      Percentile(from_commit_ms, 0.5), Percentile(from_commit_ms, 0.99),
      Percentile(from_commit_ms, 1), from_commit_ms.size(), Percentile(from_send_ms, 0.5),
      Percentile(from_send_ms, 0.99), Percentile(from_send_ms, 1), from_send_ms.size(),
      Percentile(first_from_commit_ms, 0.5), Percentile(first_from_commit_ms, 1),
      first_from_commit_ms.size(), Percentile(latency_ms, 0.5), Percentile(latency_ms, 0.99),
      Percentile(latency_ms, 1), args.clients, static_cast<long long>(skipped),
      static_cast<long long>(unmatched));
  std::printf(
      "tracker in the paced run with clients: %lld fixes (%.0f feed bytes a fix, %.1f MB/s a "
      "client), %lld samples dropped; all runs: %lld "
      "fixes, %lld samples dropped (the unpaced runs outrun it), %lld fixes flagged, %lld anchors "
      "excluded; peak RSS %.0f MiB\n",
      static_cast<long long>(after_paced.fixes - before_paced.fixes),
      static_cast<double>(paced_bytes) /
          static_cast<double>(std::max<int64_t>(1, after_paced.fixes - before_paced.fixes)),
      static_cast<double>(paced_bytes) / 1e6 / args.seconds,
      static_cast<long long>(after_paced.samples_dropped - before_paced.samples_dropped),
      static_cast<long long>(t.fixes), static_cast<long long>(t.samples_dropped),
      static_cast<long long>(t.fixes_flagged), static_cast<long long>(t.anchors_excluded),
      bench::PeakRssMiB());
  phase("report printed");
  server.Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  started->reset();
  phase("server stopped");
  std::filesystem::remove_all(dir);
  return 0;
}

}  // namespace
}  // namespace uwb

int main(int argc, char** argv) { return uwb::Main(argc, argv); }
