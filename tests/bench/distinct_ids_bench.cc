// Server memory while gateways keep sending new device ids (what any gateway token can do): a
// uwb-server child process (the real assembly, UwbServer, configured in-process so its caches
// can be set) gets one sample per new tag id, each ranging with one of 4 surveyed anchors, over
// gRPC with the client library. The server's RSS is printed every --every ids, then the ratio
// RSS(end) / RSS(500 k ids): flat memory is <= 1.2. The baseline run has every per-id cache
// unbounded (the code before the caps); --baseline 0 skips it.
//   usage: distinct_ids_bench [--ids N] [--every N] [--baseline 0|1]
//                             [--key-cache-ids N] [--max-tags N]   (the capped run's caps)
#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "server/util/log.h"
#include "server/uwb_server.h"
#include "tests/bench/bench_util.h"

namespace uwb {
namespace {

constexpr int kAnchors = 4;

struct Run {
  std::string name;
  int64_t key_cache_ids = 0;
  int64_t max_tags = 0;
  pid_t pid = 0;
  int start_fd = -1;  // parent writes one byte: start the server
  int port_fd = -1;   // child writes its port once the anchors are registered
};

std::string AnchorId(int k) { return absl::StrCat("A", k); }

// The child: waits for the go, serves until SIGTERM, exits. Forked before the parent touches
// gRPC, so the child starts from a clean library state.
[[noreturn]] void ServeChild(const Run& run, const std::filesystem::path& dir, int start_fd,
                             int port_fd) {
  prctl(PR_SET_PDEATHSIG, SIGKILL);  // never outlive the benchmark (SIGTERM is blocked)
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);
  char go = 0;
  if (read(start_fd, &go, 1) != 1) _exit(0);  // the parent ended without running us
  SetMinLogLevel(LogLevel::kWarning);
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.store.path = (dir / absl::StrCat(run.key_cache_ids, "-", run.max_tags, ".db")).string();
  config.store.durability = storage::Durability::kNormal;  // memory, not fsync, is measured
  config.store.key_cache_ids = run.key_cache_ids;
  config.positioning.max_tags = static_cast<size_t>(run.max_tags);
  if (run.max_tags == std::numeric_limits<int64_t>::max()) {
    config.positioning.tag_idle = std::chrono::hours(24 * 365);
  }
  auto server = UwbServer::Start(config);
  if (!server.ok()) {
    std::fprintf(stderr, "server: %s\n", std::string(server.status().message()).c_str());
    _exit(1);
  }
  for (int k = 0; k < kAnchors; ++k) {
    Device anchor;
    anchor.id = AnchorId(k);
    anchor.role = DeviceRole::kAnchor;
    anchor.position = Position3{10.0 * (k % 2), 10.0 * (k / 2), 2.0 + k};
    if (!(*server)->store().fleet().UpsertDevice(anchor).ok()) _exit(1);
  }
  const int port = (*server)->port();
  if (write(port_fd, &port, sizeof port) != sizeof port) _exit(1);
  int signal_number = 0;
  sigwait(&stop, &signal_number);
  (*server)->Shutdown(std::chrono::system_clock::now());
  _exit(0);
}

void Fork(Run& run, const std::filesystem::path& dir) {
  int start[2], port[2];
  if (pipe2(start, O_CLOEXEC) != 0 || pipe2(port, O_CLOEXEC) != 0) std::exit(1);
  run.pid = fork();
  if (run.pid == 0) {
    close(start[1]);  // EOF on start_fd when the parent is gone
    close(port[0]);
    ServeChild(run, dir, start[0], port[1]);
  }
  close(start[0]);
  close(port[1]);
  run.start_fd = start[1];
  run.port_fd = port[0];
}

double RssMiB(pid_t pid, const char* field) {
  std::ifstream status(absl::StrCat("/proc/", pid, "/status"));
  for (std::string line; std::getline(status, line);) {
    if (line.rfind(field, 0) == 0) return std::stod(line.substr(std::strlen(field))) / 1024.0;
  }
  return -1;
}

// One sample a new tag id; prints the server's RSS every `every` ids. Returns RSS(end) / RSS(at
// 500 k ids, or the first checkpoint when fewer).
double Drive(Run& run, int64_t ids, int64_t every) {
  const char go = 1;
  int port = 0;
  if (write(run.start_fd, &go, 1) != 1 || read(run.port_fd, &port, sizeof port) != sizeof port) {
    std::fprintf(stderr, "%s: the server did not start\n", run.name.c_str());
    std::exit(1);
  }
  // The tracker re-reads the fleet every second: let it see the anchors first.
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  sim::JigParams jig;
  jig.devices = 2;
  jig.samples_per_pair = 1;
  const RangingSample exchange = sim::SimulateJig(jig, {}, {}, 3).samples.at(0);

  client::Connection c;
  c.server = absl::StrCat("127.0.0.1:", port);
  client::GatewayOptions options;
  options.gateway_id = "gw-bench";
  options.batch_size = 2000;
  options.max_reconnects = 3;
  client::GatewayStream stream(c, options);
  std::printf("%s (key cache %s ids, tracker %s tags):\n", run.name.c_str(),
              run.key_cache_ids == std::numeric_limits<int64_t>::max()
                  ? "unbounded"
                  : absl::StrCat(run.key_cache_ids).c_str(),
              run.max_tags == std::numeric_limits<int64_t>::max()
                  ? "unbounded"
                  : absl::StrCat(run.max_tags).c_str());
  std::printf("  %10s %12s %12s %8s\n", "ids", "RSS (MiB)", "anon (MiB)", "s");
  const auto start = bench::Clock::now();
  double reference = -1, rss = -1;
  const int64_t t0_ns = 1'700'000'000'000'000'000;
  for (int64_t k = 0; k < ids; ++k) {
    RangingSample s = exchange;
    s.initiator = absl::StrCat("T", k);
    s.responder = AnchorId(static_cast<int>(k % kAnchors));
    s.seq = static_cast<uint64_t>(k + 1);
    s.time_ns = t0_ns + k * 1000;  // 1 µs apart: every tag's epoch holds one range
    if (!stream.Add(s).ok()) break;
    if ((k + 1) % every != 0 && k + 1 != ids) continue;
    if (absl::Status flushed = stream.Flush(); !flushed.ok()) {
      std::fprintf(stderr, "flush: %s\n", std::string(flushed.message()).c_str());
      std::exit(1);
    }
    // Let the tracker take what the commits handed it (it never blocks ingest).
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    rss = RssMiB(run.pid, "VmRSS:");
    std::printf("  %10lld %12.1f %12.1f %8.1f\n", static_cast<long long>(k + 1), rss,
                RssMiB(run.pid, "RssAnon:"), bench::SecondsSince(start));
    if (reference < 0 || k + 1 == 500'000) reference = rss;
  }
  const client::IngestTotals totals = stream.totals();
  if (absl::Status closed = stream.Close(); !closed.ok() || totals.accepted != ids) {
    std::fprintf(stderr, "%s: %lld of %lld samples accepted (%s)\n", run.name.c_str(),
                 static_cast<long long>(totals.accepted), static_cast<long long>(ids),
                 std::string(closed.message()).c_str());
    std::exit(1);
  }
  kill(run.pid, SIGTERM);
  waitpid(run.pid, nullptr, 0);
  return rss / reference;
}

}  // namespace
}  // namespace uwb

int main(int argc, char** argv) {
  int64_t ids = 2'000'000, every = 250'000;
  bool baseline = true;
  uwb::storage::StoreOptions store_defaults;
  uwb::live::TrackerOptions tracker_defaults;
  int64_t key_cache_ids = store_defaults.key_cache_ids;
  int64_t max_tags = static_cast<int64_t>(tracker_defaults.max_tags);
  for (int k = 1; k + 1 < argc; k += 2) {
    const std::string flag = argv[k];
    const int64_t value = std::stoll(argv[k + 1]);
    if (flag == "--ids") ids = value;
    if (flag == "--every") every = value;
    if (flag == "--baseline") baseline = value != 0;
    if (flag == "--key-cache-ids") key_cache_ids = value;
    if (flag == "--max-tags") max_tags = value;
  }
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / absl::StrCat("distinct-ids-bench-", getpid());
  std::filesystem::create_directories(dir);
  constexpr int64_t kUnbounded = std::numeric_limits<int64_t>::max();
  std::vector<uwb::Run> runs = {{"capped", key_cache_ids, max_tags}};
  if (baseline) runs.push_back({"unbounded (before)", kUnbounded, kUnbounded});
  for (uwb::Run& run : runs) uwb::Fork(run, dir);  // before this process uses gRPC

  std::printf("%lld distinct tag ids, one sample each, 4 surveyed anchors\n",
              static_cast<long long>(ids));
  std::vector<double> ratios;
  for (uwb::Run& run : runs) ratios.push_back(uwb::Drive(run, ids, every));
  for (size_t k = 0; k < runs.size(); ++k) {
    std::printf(
        "%-20s RSS(end) / RSS(500 k ids) = %.2f%s\n", runs[k].name.c_str(), ratios[k],
        k == 0 ? (ratios[k] <= 1.2 ? "  (target <= 1.2: met)" : "  (target <= 1.2: MISSED)") : "");
  }
  std::filesystem::remove_all(dir);
  return 0;
}
