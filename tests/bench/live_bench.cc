// Latency and capacity of live fixes (issue 10), through an in-process uwb-server on loopback
// with its real SQLite file (durability full), real GatewayStreams and a real WatchPositions
// watcher. Tags range 8 surveyed anchors (3D) in rounds at 10 Hz, each exchange stamped on the
// tag's own clock; gateways send them in real time. For every round it measures, at the
// watcher, the time from the commit of the round's last exchange (its batch's ack, the
// baseline measured in the same run) to the fix, and from the gateway's Add of it. Scenarios:
//   20, 200 tags live; 200 tags while a bulk import streams as fast as it can; 1000 tags live
//   (10 k fixes/s); a 200-tag log replayed without times as fast as ingest allows; the tracker
//   alone fed 10 k rounds/s, then as fast as it takes them (its capacity).
// Prints fixes / rounds, p50 / p99 / max, and the tracker's drop counters.
//   usage: live_bench [--seconds S] [--only 20|200|bulk|1000|replay|tracker] [--linger-ms L]
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <map>
#include <mutex>
#include <random>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/gateway_stream.h"
#include "server/util/log.h"
#include "server/uwb_server.h"
#include "tests/bench/bench_util.h"
#include "tests/live/tag_exchanges.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

using bench::Clock;
using live::test::Exchange;
using live::test::TagRadio;

constexpr int kAnchors = 8;
constexpr double kRoundS = 0.1;
constexpr int64_t kRoundsPerTag = 1'000'000;  // code = tag * kRoundsPerTag + round

std::vector<Eigen::Vector3d> Anchors() {
  std::vector<Eigen::Vector3d> a;
  for (int k = 0; k < kAnchors; ++k) {
    const double s = 70.0 * k / kAnchors;
    Eigen::Vector3d p = s < 20   ? Eigen::Vector3d(s, 0, 0)
                        : s < 35 ? Eigen::Vector3d(20, s - 20, 0)
                        : s < 55 ? Eigen::Vector3d(55 - s, 15, 0)
                                 : Eigen::Vector3d(0, 70 - s, 0);
    p.z() = k % 2 == 0 ? 2.7 : 0.3;
    a.push_back(p);
  }
  return a;
}

int64_t UnixNow() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

struct Tag {
  std::string id;
  Eigen::Vector3d position;
  TagRadio radio;
  double phase_s = 0;  // its rounds start at phase + r * 100 ms
};

std::vector<Tag> Tags(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> x(1, 19), y(1, 14), ppm(-20, 20);
  std::vector<Tag> tags(n);
  for (int t = 0; t < n; ++t) {
    tags[t].id = absl::StrCat("T", t);
    tags[t].position = {x(rng), y(rng), 1.2};
    tags[t].radio.origin_ticks = rng() & kTimestampMask;
    tags[t].radio.ppm = ppm(rng);
    tags[t].phase_s = kRoundS * t / n;
  }
  return tags;
}

// Per round (code): when its last exchange was added and acknowledged, and its fix watched.
struct Timeline {
  std::mutex mu;
  std::map<int64_t, Clock::time_point> added, acked, watched;
  std::map<std::string, int64_t> round0_unix_ns;  // tag -> time_ns of its round 0
};

struct Server {
  std::filesystem::path dir;
  std::unique_ptr<UwbServer> server;
  client::Connection connection;
};

Server StartServer(const std::string& name) {
  Server s;
  s.dir = std::filesystem::temp_directory_path() / absl::StrCat("live_bench_", getpid(), "_", name);
  std::filesystem::remove_all(s.dir);
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.store.path = (s.dir / "uwb.db").string();
  config.positioning.stats_log_interval = std::chrono::milliseconds(0);
  auto server = UwbServer::Start(config);
  if (!server.ok()) {
    std::fprintf(stderr, "server: %s\n", std::string(server.status().message()).c_str());
    std::exit(1);
  }
  s.server = *std::move(server);
  const std::vector<Eigen::Vector3d> anchors = Anchors();
  for (int k = 0; k < kAnchors; ++k) {
    Device d;
    d.id = absl::StrCat("A", k);
    d.role = DeviceRole::kAnchor;
    d.position = Position3{anchors[k].x(), anchors[k].y(), anchors[k].z()};
    (void)s.server->store().fleet().UpsertDevice(d);
  }
  s.server->tracker().Invalidate();
  s.connection.server = absl::StrCat("127.0.0.1:", s.server->port());
  return s;
}

void StopServer(Server& s) {
  s.server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  s.server.reset();
  std::filesystem::remove_all(s.dir);
}

// Reads every fix from a WatchPositions stream until cancelled.
class Watcher {
 public:
  Watcher(const client::Connection& c, Timeline& timeline) : timeline_(timeline) {
    stub_ = v1::Positioning::NewStub(*client::MakeChannel(c));
    stream_ = stub_->WatchPositions(&context_, {});
    thread_ = std::thread([this] {
      v1::TagPosition p;
      while (stream_->Read(&p)) {
        const auto now = Clock::now();
        ++count_;
        std::lock_guard lock(timeline_.mu);
        auto it = timeline_.round0_unix_ns.find(p.tag_id());
        if (it == timeline_.round0_unix_ns.end()) continue;
        const int64_t round = std::llround((p.time_ns() - it->second) / (kRoundS * 1e9));
        const int64_t tag = std::stoll(p.tag_id().substr(1));
        timeline_.watched.emplace(tag * kRoundsPerTag + round, now);
      }
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // registered
  }
  ~Watcher() {
    context_.TryCancel();
    thread_.join();
  }
  int64_t count() const { return count_; }

 private:
  Timeline& timeline_;
  std::unique_ptr<v1::Positioning::Stub> stub_;
  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReader<v1::TagPosition>> stream_;
  std::atomic<int64_t> count_{0};
  std::thread thread_;
};

client::GatewayOptions GatewayFor(const std::string& id, Timeline* timeline, int linger_ms) {
  client::GatewayOptions o;
  o.gateway_id = id;
  o.linger = std::chrono::milliseconds(linger_ms);
  if (timeline != nullptr) {
    o.on_acked = [timeline](const std::vector<int64_t>& codes) {
      const auto now = Clock::now();
      std::lock_guard lock(timeline->mu);
      for (int64_t c : codes) timeline->acked[c] = now;  // acks in order: the last is the latest
    };
  }
  return o;
}

// One gateway streaming `tags`' rounds in real time for `seconds`.
int64_t RunGateway(const Server& s, const std::vector<const Tag*>& tags, double seconds,
                   const std::string& id, Timeline& timeline, int linger_ms,
                   Clock::time_point start) {
  client::GatewayStream stream(s.connection, GatewayFor(id, &timeline, linger_ms));
  const std::vector<Eigen::Vector3d> anchors = Anchors();
  struct Event {
    double t_s;
    const Tag* tag;
    int64_t round;
    int anchor;
  };
  std::vector<Event> events;
  const int64_t rounds = static_cast<int64_t>(seconds / kRoundS);
  for (const Tag* tag : tags) {
    for (int64_t r = 0; r < rounds; ++r) {
      for (int k = 0; k < kAnchors; ++k) {
        events.push_back({tag->phase_s + r * kRoundS + k * 1e-3, tag, r, k});
      }
    }
  }
  std::sort(events.begin(), events.end(),
            [](const Event& a, const Event& b) { return a.t_s < b.t_s; });
  for (const Event& e : events) {
    std::this_thread::sleep_until(start + std::chrono::nanoseconds(std::llround(e.t_s * 1e9)));
    const int64_t unix_ns = UnixNow();
    RangingSample sample =
        Exchange(e.tag->id, absl::StrCat("A", e.anchor), 10.0 + e.t_s,
                 (e.tag->position - anchors[e.anchor]).norm(), e.tag->radio, unix_ns);
    const int64_t code = std::stoll(e.tag->id.substr(1)) * kRoundsPerTag + e.round;
    {
      std::lock_guard lock(timeline.mu);
      if (e.round == 0 && e.anchor == 0) timeline.round0_unix_ns[e.tag->id] = unix_ns;
      if (e.anchor == kAnchors - 1) timeline.added[code] = Clock::now();
    }
    if (!stream.Add(sample, code).ok()) break;
  }
  (void)stream.Close();
  return static_cast<int64_t>(events.size());
}

// Streams anchor-pair exchanges (stored, not positioned) as fast as possible until `stop`.
int64_t RunBulk(const Server& s, const std::atomic<bool>& stop) {
  client::GatewayOptions o = GatewayFor("gw-bulk", nullptr, 20);
  client::GatewayStream stream(s.connection, o);
  int64_t n = 0;
  TagRadio radio;
  for (; !stop; ++n) {
    RangingSample sample = Exchange("A0", absl::StrCat("A", 1 + n % 7), 1e-3 * n, 10.0, radio);
    sample.seq = static_cast<uint64_t>(n + 1);
    if (!stream.Add(sample).ok()) break;
  }
  (void)stream.Close();
  return n;
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())))];
}

void WaitQuiet(live::PositionTracker& tracker) {
  int64_t last = -1;
  for (int k = 0; k < 100; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const int64_t fixes = tracker.stats().fixes;
    if (fixes == last) break;
    last = fixes;
  }
}

void PrintDrops(const live::TrackerStats& s) {
  std::printf(
      "    tracker: samples dropped %lld, late %lld; fixes %lld, stored %lld, not stored %lld, "
      "skipped by watchers %lld; epochs complete %lld, by deadline %lld, skipped %lld\n",
      static_cast<long long>(s.samples_dropped), static_cast<long long>(s.samples_late),
      static_cast<long long>(s.fixes), static_cast<long long>(s.fixes_stored),
      static_cast<long long>(s.fixes_not_stored), static_cast<long long>(s.watcher_fixes_skipped),
      static_cast<long long>(s.epochs_complete), static_cast<long long>(s.epochs_deadline),
      static_cast<long long>(s.epochs_skipped));
}

void Live(const std::string& name, int n_tags, int gateways, double seconds, bool bulk,
          int linger_ms) {
  Server s = StartServer(name);
  Timeline timeline;
  std::vector<Tag> tags = Tags(n_tags, 11);
  int64_t watched = 0, bulk_samples = 0;
  double bulk_rate = 0;
  {
    Watcher watcher(s.connection, timeline);
    std::atomic<bool> stop{false};
    std::thread bulk_thread;
    const auto bulk_start = Clock::now();
    if (bulk) bulk_thread = std::thread([&] { bulk_samples = RunBulk(s, stop); });
    const auto start = Clock::now() + std::chrono::milliseconds(200);
    std::vector<std::thread> threads;
    for (int g = 0; g < gateways; ++g) {
      threads.emplace_back([&, g] {
        std::vector<const Tag*> mine;
        for (int t = g; t < n_tags; t += gateways) mine.push_back(&tags[t]);
        RunGateway(s, mine, seconds, absl::StrCat("gw-", g), timeline, linger_ms, start);
      });
    }
    for (std::thread& t : threads) t.join();
    stop = true;
    if (bulk_thread.joinable()) bulk_thread.join();
    bulk_rate = static_cast<double>(bulk_samples) / bench::SecondsSince(bulk_start);
    WaitQuiet(s.server->tracker());
    watched = watcher.count();
  }
  // Rounds after the first second: a tag's first round has no anchor set to expect yet.
  std::vector<double> from_commit, from_add;
  int64_t rounds = 0, fixed = 0;
  {
    std::lock_guard lock(timeline.mu);
    for (const auto& [code, added] : timeline.added) {
      if (code % kRoundsPerTag < static_cast<int64_t>(1.0 / kRoundS)) continue;
      ++rounds;
      auto w = timeline.watched.find(code);
      auto a = timeline.acked.find(code);
      if (w == timeline.watched.end()) continue;
      ++fixed;
      from_add.push_back(1e3 * bench::Seconds(w->second - added));
      if (a != timeline.acked.end())
        from_commit.push_back(1e3 * bench::Seconds(w->second - a->second));
    }
  }
  const live::TrackerStats stats = s.server->tracker().stats();
  const int64_t total_rounds =
      static_cast<int64_t>(n_tags) * static_cast<int64_t>(seconds / kRoundS);
  std::printf(
      "%s: %d tags x 10 Hz x %d anchors, %d gateways, %.0f s, linger %d ms%s\n", name.c_str(),
      n_tags, kAnchors, gateways, seconds, linger_ms,
      bulk ? absl::StrCat(", bulk import ", static_cast<int64_t>(bulk_rate), " samples/s").c_str()
           : "");
  std::printf("    fixes / rounds: %lld / %lld = %.4f (watched %lld, %.0f fixes/s)\n",
              static_cast<long long>(stats.fixes), static_cast<long long>(total_rounds),
              static_cast<double>(stats.fixes) / static_cast<double>(total_rounds),
              static_cast<long long>(watched), static_cast<double>(stats.fixes) / seconds);
  std::printf(
      "    commit -> watcher (ms, %lld of %lld rounds after 1 s): p50 %.1f  p99 %.1f  max %.1f\n",
      static_cast<long long>(fixed), static_cast<long long>(rounds), Percentile(from_commit, 0.5),
      Percentile(from_commit, 0.99), Percentile(from_commit, 1.0));
  std::printf("    gateway add -> watcher (ms):  p50 %.1f  p99 %.1f  max %.1f\n",
              Percentile(from_add, 0.5), Percentile(from_add, 0.99), Percentile(from_add, 1.0));
  PrintDrops(stats);
  StopServer(s);
}

void Replay(int n_tags, double seconds) {
  Server s = StartServer("replay");
  std::vector<Tag> tags = Tags(n_tags, 12);
  const std::vector<Eigen::Vector3d> anchors = Anchors();
  const int64_t rounds = static_cast<int64_t>(seconds / kRoundS);
  std::vector<RangingSample> log;
  for (int64_t r = 0; r < rounds; ++r) {
    for (const Tag& tag : tags) {
      for (int k = 0; k < kAnchors; ++k) {
        // No time_ns: the log of issue 10 item 4, replayed.
        log.push_back(Exchange(tag.id, absl::StrCat("A", k),
                               10.0 + tag.phase_s + r * kRoundS + k * 1e-3,
                               (tag.position - anchors[k]).norm(), tag.radio));
        log.back().seq = log.size();
      }
    }
  }
  const auto start = Clock::now();
  {
    client::GatewayStream stream(s.connection, GatewayFor("gw-replay", nullptr, 20));
    for (const RangingSample& sample : log) {
      if (!stream.Add(sample).ok()) break;
    }
    (void)stream.Close();
  }
  const double ingest_s = bench::SecondsSince(start);
  WaitQuiet(s.server->tracker());
  s.server->tracker().FlushStore();
  const live::TrackerStats stats = s.server->tracker().stats();
  const int64_t total = rounds * n_tags;
  std::printf("replay: %d tags x %lld rounds x %d anchors without time_ns, %zu samples\n", n_tags,
              static_cast<long long>(rounds), kAnchors, log.size());
  std::printf("    ingest %.0f samples/s; fixes / rounds: %lld / %lld = %.4f, stored %lld\n",
              static_cast<double>(log.size()) / ingest_s, static_cast<long long>(stats.fixes),
              static_cast<long long>(total),
              static_cast<double>(stats.fixes) / static_cast<double>(total),
              static_cast<long long>(stats.fixes_stored));
  PrintDrops(stats);
  StopServer(s);
}

// The tracker alone (real store, no gRPC): 1000 tags' rounds offered as committed batches of
// 500, first paced at 10 k rounds/s, then as fast as the tracker takes them. The second is its
// capacity, the baseline the paced rate is compared with.
void TrackerCapacity(double seconds) {
  Server s = StartServer("tracker");
  live::PositionTracker& tracker = s.server->tracker();
  std::vector<Tag> tags = Tags(1000, 13);
  const std::vector<Eigen::Vector3d> anchors = Anchors();
  auto make = [&](int64_t first_round, int64_t rounds) {
    std::vector<std::vector<RangingSample>> batches(1);
    for (int64_t r = first_round; r < first_round + rounds; ++r) {
      for (const Tag& tag : tags) {
        for (int k = 0; k < kAnchors; ++k) {
          if (batches.back().size() == 500) batches.emplace_back();
          batches.back().push_back(Exchange(tag.id, absl::StrCat("A", k),
                                            10.0 + tag.phase_s + r * kRoundS + k * 1e-3,
                                            (tag.position - anchors[k]).norm(), tag.radio, 1));
          batches.back().back().time_ns = 1'700'000'000'000'000'000 + r * 100'000'000;
          batches.back().back().gateway = "gw-0";
        }
      }
    }
    return batches;
  };
  const int64_t paced_rounds = static_cast<int64_t>(seconds / kRoundS);
  auto paced = make(0, paced_rounds);
  const auto start = Clock::now();
  const double batch_s = seconds / static_cast<double>(paced.size());
  for (size_t b = 0; b < paced.size(); ++b) {
    std::this_thread::sleep_until(start +
                                  std::chrono::nanoseconds(std::llround(b * batch_s * 1e9)));
    tracker.Offer(std::move(paced[b]));
  }
  WaitQuiet(tracker);
  const live::TrackerStats after_paced = tracker.stats();
  std::printf("tracker alone, 1000 tags x 8 anchors paced at %.0f fixes/s for %.0f s:\n",
              1000 / kRoundS, seconds);
  std::printf("    fixes / rounds: %lld / %lld = %.4f\n", static_cast<long long>(after_paced.fixes),
              static_cast<long long>(paced_rounds * 1000),
              static_cast<double>(after_paced.fixes) / static_cast<double>(paced_rounds * 1000));
  PrintDrops(after_paced);
  // As fast as it goes: offer while its queue has room (Offer never blocks; it would drop).
  auto burst = make(paced_rounds, 100);
  const auto burst_start = Clock::now();
  // Samples not yet turned into a fix (every round here has all 8 anchors): the queue.
  auto queued = [&] {
    const live::TrackerStats st = tracker.stats();
    return st.samples_offered - st.samples_dropped - kAnchors * (st.fixes + st.epochs_skipped);
  };
  for (auto& batch : burst) {
    while (queued() > 100'000) std::this_thread::sleep_for(std::chrono::microseconds(200));
    tracker.Offer(std::move(batch));
  }
  while (tracker.stats().fixes + tracker.stats().epochs_skipped <
         after_paced.fixes + after_paced.epochs_skipped + 100 * 1000) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    if (bench::SecondsSince(burst_start) > 120) break;
  }
  const double burst_s = bench::SecondsSince(burst_start);
  const live::TrackerStats end = tracker.stats();
  const double capacity = static_cast<double>(end.fixes - after_paced.fixes) / burst_s;
  std::printf("    capacity: %.0f fixes/s (%.0f samples/s) = %.1f x the 10 k fixes/s target\n",
              capacity, capacity * kAnchors, capacity / 1e4);
  tracker.FlushStore();
  PrintDrops(tracker.stats());
  StopServer(s);
}

}  // namespace
}  // namespace uwb

int main(int argc, char** argv) {
  double seconds = 10;
  std::string only;
  int linger_ms = uwb::client::GatewayOptions{}.linger.count();
  for (int k = 1; k + 1 < argc; k += 2) {
    const std::string flag = argv[k];
    if (flag == "--seconds") {
      seconds = std::stod(argv[k + 1]);
    } else if (flag == "--only") {
      only = argv[k + 1];
    } else if (flag == "--linger-ms") {
      linger_ms = std::stoi(argv[k + 1]);
    } else {
      std::fprintf(stderr,
                   "usage: live_bench [--seconds S] [--only 20|200|bulk|1000|replay|tracker] "
                   "[--linger-ms L]\n");
      return 2;
    }
  }
  uwb::SetMinLogLevel(uwb::LogLevel::kWarning);
  auto want = [&](const char* name) { return only.empty() || only == name; };
  if (want("20")) uwb::Live("20 tags", 20, 1, seconds, false, linger_ms);
  if (want("200")) uwb::Live("200 tags", 200, 4, seconds, false, linger_ms);
  if (want("bulk")) uwb::Live("200 tags + bulk import", 200, 4, seconds, true, linger_ms);
  if (want("1000")) uwb::Live("1000 tags", 1000, 8, seconds, false, linger_ms);
  if (want("replay")) uwb::Replay(200, 30);
  if (want("tracker")) uwb::TrackerCapacity(seconds);
  return 0;
}
