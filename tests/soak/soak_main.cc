// soak: the real uwb-server under load and chaos for a bounded time (issue 15). Eight gateways
// stream simulated DS-TWR samples through the client library, dashboards poll and watch
// positions over gRPC and HTTP, an operator starts and cancels calibration jobs — while the
// server is SIGKILLed and restarted on the same database and ports at random moments and the
// database's disk (a small tmpfs, where mounting is allowed) fills up and frees. At the end,
// with the server stopped cleanly, the database must hold every sample sent exactly once,
// every job must be in a final state, the server's RSS and threads must have stayed flat, and
// its logs must hold no sanitizer report. Exit 0 only then; otherwise 1 with each failed check
// named, and the work folder (server logs, the database) kept. Flags: see Usage().
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sqlite3.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/connection.h"
#include "client/sim/scenario.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "tests/soak/disk_chaos.h"
#include "tests/soak/server_supervisor.h"
#include "tests/soak/stored_counts.h"
#include "tests/soak/workload.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb::soak {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using std::chrono::seconds;

struct Options {
  int seconds = 180;
  uint64_t seed = 1;
  std::string server_binary = UWB_SERVER_BINARY;
  std::string work_dir;  // empty: a new /tmp/uwb-soak.XXXXXX
  int gateways = 8;
  double rate = 100;  // samples per second per gateway
  double kill_min_s = 10, kill_max_s = 30;
  double disk_min_s = 15, disk_max_s = 40;
  int64_t tmpfs_mib = 0;  // 0: 64 MiB, more for long runs
};

const char* Usage() {
  return "usage: soak [--seconds N (180)] [--seed N (1)] [--server-binary PATH]\n"
         "            [--work-dir DIR (new /tmp/uwb-soak.*)] [--gateways N (8)]\n"
         "            [--rate SAMPLES_PER_S_PER_GATEWAY (100)] [--kill-every MIN:MAX (10:30 s)]\n"
         "            [--disk-full-every MIN:MAX (15:40 s)] [--tmpfs-mib N (64, more for long "
         "runs)]\n";
}

// Exit 2 naming the flag, the value and what is accepted.
[[noreturn]] void BadFlag(const std::string& flag, const std::string& value,
                          const std::string& accepted) {
  std::cerr << "soak: " << flag << " '" << value << "' is not accepted; expected " << accepted
            << "\n"
            << Usage();
  std::exit(2);
}

Options ParseOptions(int argc, char** argv) {
  Options o;
  for (int k = 1; k < argc; ++k) {
    const std::string flag = argv[k];
    if (flag == "--help" || flag == "-h") {
      std::cout << Usage();
      std::exit(0);
    }
    if (k + 1 >= argc) BadFlag(flag, "", "a flag followed by its value");
    const std::string value = argv[++k];
    if (flag == "--seconds") {
      if (!absl::SimpleAtoi(value, &o.seconds) || o.seconds < 10 || o.seconds > 7 * 86400) {
        BadFlag(flag, value, "whole seconds, 10 to 604800");
      }
    } else if (flag == "--seed") {
      if (!absl::SimpleAtoi(value, &o.seed)) BadFlag(flag, value, "an unsigned integer");
    } else if (flag == "--server-binary") {
      if (access(value.c_str(), X_OK) != 0) BadFlag(flag, value, "an executable file");
      o.server_binary = value;
    } else if (flag == "--work-dir") {
      o.work_dir = value;
    } else if (flag == "--gateways") {
      if (!absl::SimpleAtoi(value, &o.gateways) || o.gateways < 1 || o.gateways > 64) {
        BadFlag(flag, value, "1 to 64");
      }
    } else if (flag == "--rate") {
      if (!absl::SimpleAtod(value, &o.rate) || !(o.rate >= 1 && o.rate <= 20000)) {
        BadFlag(flag, value, "samples per second per gateway, 1 to 20000");
      }
    } else if (flag == "--kill-every" || flag == "--disk-full-every") {
      double& min = flag == "--kill-every" ? o.kill_min_s : o.disk_min_s;
      double& max = flag == "--kill-every" ? o.kill_max_s : o.disk_max_s;
      const std::vector<std::string> parts = absl::StrSplit(value, ':');
      if (parts.size() != 2 || !absl::SimpleAtod(parts[0], &min) ||
          !absl::SimpleAtod(parts[1], &max) || !(min >= 1) || !(max >= min)) {
        BadFlag(flag, value, "MIN:MAX seconds, 1 <= MIN <= MAX (none: MIN beyond --seconds)");
      }
    } else if (flag == "--tmpfs-mib") {
      if (!absl::SimpleAtoi(value, &o.tmpfs_mib) || o.tmpfs_mib < 16) {
        BadFlag(flag, value, "MiB, at least 16");
      }
    } else {
      BadFlag("flag", flag,
              "one of --seconds --seed --server-binary --work-dir --gateways "
              "--rate --kill-every --disk-full-every --tmpfs-mib --help");
    }
  }
  return o;
}

int FreeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(address);
  int port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
    port = ntohs(address.sin_port);
  }
  close(fd);
  return port;
}

std::string Token(const std::string& who) {
  return absl::StrCat("soak-token-", who, "-0123456789");
}

// What the chaos thread does, when: drawn from the seed before the run, printed at its start.
struct ChaosEvent {
  double at_s = 0;
  bool disk_full = false;  // else: SIGKILL
  double hold_s = 0;       // disk full: how long the full disk is kept after it is noticed
  double restart_after_s = 0;
  bool kill_while_full = false;  // disk full: SIGKILL once noticed, restart on the full disk
};

std::vector<ChaosEvent> Schedule(const Options& o, bool disk, std::mt19937_64& rng) {
  // The last stretch is quiet: the clients must be seen working after the last restart.
  const double quiet_s = std::min(15.0, o.seconds / 4.0);
  std::vector<ChaosEvent> events;
  for (double t = std::uniform_real_distribution<>(o.kill_min_s, o.kill_max_s)(rng);
       t < o.seconds - quiet_s;
       t += std::uniform_real_distribution<>(o.kill_min_s, o.kill_max_s)(rng)) {
    events.push_back({.at_s = t, .restart_after_s = std::uniform_real_distribution<>(0, 2)(rng)});
  }
  if (disk) {
    std::uniform_real_distribution<> gap(o.disk_min_s, o.disk_max_s);
    // Ends earlier than the kills: an episode lasts until the server notices and recovers.
    for (double t = gap(rng); t < o.seconds - 2 * quiet_s; t += gap(rng)) {
      const double hold_s = std::uniform_real_distribution<>(2, 5)(rng);
      events.push_back({.at_s = t,
                        .disk_full = true,
                        .hold_s = hold_s,
                        .kill_while_full = std::bernoulli_distribution(0.3)(rng)});
    }
  }
  std::sort(events.begin(), events.end(),
            [](const ChaosEvent& a, const ChaosEvent& b) { return a.at_s < b.at_s; });
  return events;
}

struct Resources {
  double t_s;
  int incarnation;
  double age_s;  // since this incarnation was first sampled
  ProcStatus status;
};

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : (v[v.size() / 2 - 1] + v[v.size() / 2]) / 2;
}

// Health.Check: SERVING, NOT_SERVING, or nullopt when the server does not answer.
std::optional<bool> Serving(grpc::health::v1::Health::Stub& health) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + milliseconds(500));
  grpc::health::v1::HealthCheckResponse response;
  if (!health.Check(&context, {}, &response).ok()) return std::nullopt;
  return response.status() == grpc::health::v1::HealthCheckResponse::SERVING;
}

struct DiskEpisode {
  double at_s = 0;
  double ballast_mib = 0;
  // Health NOT_SERVING or a gateway told "full"; SERVING again after the ballast was deleted.
  std::optional<double> noticed_after_s = std::nullopt;
  std::optional<double> recovered_after_s = std::nullopt;
  std::string killed = "";  // when killed while full: whether it started again on the full disk
};

// Waits (bounded) until no job is queued or running; false if some still are.
bool WaitJobsFinal(const client::Connection& connection, seconds timeout) {
  auto stub = v1::Calibration::NewStub(*client::MakeChannel(connection));
  const auto deadline = Clock::now() + timeout;
  while (Clock::now() < deadline) {
    grpc::ClientContext context;
    client::AttachToken(connection, context);
    context.set_deadline(std::chrono::system_clock::now() + seconds(3));
    v1::ListJobsResponse response;
    if (stub->ListJobs(&context, {}, &response).ok()) {
      bool busy = false;
      for (const v1::CalibrationJob& job : response.jobs()) {
        busy =
            busy || job.status() == v1::JOB_STATUS_QUEUED || job.status() == v1::JOB_STATUS_RUNNING;
      }
      if (!busy) return true;
    }
    std::this_thread::sleep_for(milliseconds(250));
  }
  return false;
}

int Run(const Options& o) {
  const auto t0 = Clock::now();
  auto elapsed = [t0] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  std::mt19937_64 rng(o.seed);

  std::filesystem::path work = o.work_dir;
  if (work.empty()) {
    std::string pattern = "/tmp/uwb-soak.XXXXXX";
    if (mkdtemp(pattern.data()) == nullptr) {
      std::perror("soak: mkdtemp");
      return 1;
    }
    work = pattern;
  }
  const std::filesystem::path logs = work / "logs", db_dir = work / "db";
  std::filesystem::create_directories(logs);
  std::cout << "soak: seed=" << o.seed << " seconds=" << o.seconds << " work=" << work.string()
            << " server=" << o.server_binary << std::endl;

  // The samples: one site, tag k's exchanges through gateway k, the anchors' own exchanges
  // (what calibration needs) shared out in turn; enough simulated time for the run (at most
  // 300 s, then repeated with later times and new seqs).
  sim::SiteParams site;
  site.anchors = 8;
  site.tags = o.gateways;
  site.three_d = true;
  site.anchor_samples_min = site.anchor_samples_max = 30;
  const double per_tag_rate = site.tag_rate_hz * site.anchors;
  site.duration_s = std::min(300.0, o.rate * o.seconds / per_tag_rate + 5);
  const sim::Simulation simulation = sim::SimulateSite(site, {}, {}, o.seed);
  std::vector<std::vector<RangingSample>> per_gateway(o.gateways);
  size_t anchor_turn = 0;
  for (const RangingSample& s : simulation.samples) {
    const std::string& tag = s.initiator[0] == 'T' ? s.initiator : s.responder;
    size_t k = tag[0] == 'T' ? std::stoul(tag.substr(1)) : anchor_turn++ % o.gateways;
    per_gateway[k].push_back(s);
  }
  const int64_t span_ns =
      *simulation.samples.back().time_ns - *simulation.samples.front().time_ns + 1'000'000'000;

  // Disk: a tmpfs of its own when allowed; sized for the run's samples (~150 B each stored).
  DiskChaos disk(db_dir);
  const int64_t expected_samples = static_cast<int64_t>(o.rate * o.gateways * o.seconds);
  const int64_t tmpfs_mib = o.tmpfs_mib > 0
                                ? o.tmpfs_mib
                                : std::max<int64_t>(64, 16 + expected_samples * 300 / (1 << 20));
  if (absl::Status mounted = disk.Mount(tmpfs_mib); !mounted.ok()) {
    std::cout << "disk-full chaos skipped: " << mounted.message() << std::endl;
    std::filesystem::create_directories(db_dir);
  } else {
    std::cout << "soak: database on a " << tmpfs_mib << " MiB tmpfs at " << db_dir.string()
              << std::endl;
  }
  const std::string db_path = (db_dir / "uwb.db").string();

  const std::filesystem::path tokens = work / "tokens.txt";
  {
    std::ofstream out(tokens);
    out << "operator " << Token("operator") << " soak-operator\n"
        << "viewer " << Token("viewer") << " soak-viewer\n";
    for (int k = 0; k < o.gateways; ++k) {
      out << "gateway " << Token(absl::StrCat("gw-", k)) << " gw-" << k << "\n";
    }
  }
  std::filesystem::permissions(
      tokens, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  const int port = FreeLoopbackPort();
  int http_port = FreeLoopbackPort();
  while (http_port == port) http_port = FreeLoopbackPort();
  const std::string address = absl::StrCat("127.0.0.1:", port);
  ServerSupervisor server(
      o.server_binary,
      {"--listen", address, "--http-listen", absl::StrCat("127.0.0.1:", http_port), "--db", db_path,
       "--auth-tokens", tokens.string(), "--shutdown-grace-s", "5", "--positions-stats-log-s",
       "10"},
      logs);
  std::vector<std::string> failures;
  auto fail = [&](const std::string& check, const std::string& detail) {
    failures.push_back(check);
    std::cout << "FAIL " << check << ": " << detail << std::endl;
  };
  auto keep_and_exit = [&](int code) {
    std::cout << "soak: server logs and database kept in " << work.string() << std::endl;
    return code;
  };
  if (!server.Start(seconds(60))) {
    fail("start", absl::StrCat("uwb-server did not start; see ", logs.string()));
    return keep_and_exit(1);
  }
  auto connection = [&](const std::string& who) {
    client::Connection c;
    c.server = address;
    c.token = Token(who);
    return c;
  };
  if (std::string error; !RegisterDevices(connection("operator"), simulation, &error)) {
    fail("register", error);
    return keep_and_exit(1);
  }

  const std::vector<ChaosEvent> events = Schedule(o, disk.mounted(), rng);
  std::vector<std::string> plan;
  for (const ChaosEvent& e : events) {
    plan.push_back(absl::StrFormat(
        "%s@%.1f", e.disk_full ? (e.kill_while_full ? "disk-full+kill" : "disk-full") : "kill",
        e.at_s));
  }
  std::cout << "soak: chaos schedule: " << absl::StrJoin(plan, " ") << std::endl;

  // Load.
  const Incarnation incarnation = [&server] { return server.incarnation(); };
  std::vector<std::unique_ptr<Gateway>> gateways;
  for (int k = 0; k < o.gateways; ++k) {
    const std::string id = absl::StrCat("gw-", k);
    gateways.push_back(
        std::make_unique<Gateway>(connection(id), id, per_gateway[k], span_ns, o.rate));
  }
  for (auto& g : gateways) g->Start();
  std::vector<std::unique_ptr<GrpcPoller>> grpc_pollers;
  for (int k = 0; k < 2; ++k) {
    grpc_pollers.push_back(std::make_unique<GrpcPoller>(connection("viewer"), incarnation,
                                                        milliseconds(500 + 200 * k)));
  }
  auto http_poller =
      std::make_unique<HttpPoller>(http_port, Token("viewer"), incarnation, milliseconds(700));
  auto watcher = std::make_unique<Watcher>(connection("viewer"), incarnation);
  auto calibration = std::make_unique<CalibrationDriver>(connection("operator"), rng());

  // Resources.
  std::mutex resources_mu;
  std::vector<Resources> resources;
  std::atomic<bool> stop_sampler{false};
  std::thread sampler([&] {
    std::map<int, double> first_seen;
    while (!stop_sampler) {
      const pid_t pid = server.pid();
      const int inc = server.incarnation();
      if (pid > 0) {
        if (std::optional<ProcStatus> status = ReadProcStatus(pid)) {
          const double t = elapsed();
          first_seen.emplace(inc, t);
          std::lock_guard lock(resources_mu);
          resources.push_back({t, inc, t - first_seen[inc], *status});
        }
      }
      // Every 2 s; every second in short runs, so that each quarter has a few samples.
      const int steps = o.seconds < 120 ? 10 : 20;
      for (int k = 0; k < steps && !stop_sampler; ++k)
        std::this_thread::sleep_for(milliseconds(100));
    }
  });

  // Chaos, on this thread.
  auto health = grpc::health::v1::Health::NewStub(*client::MakeChannel(connection("viewer")));
  auto disk_full_errors = [&] {
    int64_t n = 0;
    for (auto& g : gateways) n += g->disk_full_errors();
    return n;
  };
  std::vector<DiskEpisode> episodes;
  auto sleep_until = [&](double t_s) {
    while (elapsed() < t_s) {
      server.Watch();
      std::this_thread::sleep_for(milliseconds(100));
    }
  };
  double next_progress = 10;
  for (const ChaosEvent& e : events) {
    while (elapsed() < e.at_s) {
      sleep_until(std::min(e.at_s, next_progress));
      if (elapsed() >= next_progress) {
        int64_t sent = 0, acked = 0;
        for (auto& g : gateways) sent += g->sent(), acked += g->acked();
        std::cout << absl::StrFormat("soak: t=%.0f incarnation=%d sent=%d acked=%d", elapsed(),
                                     server.incarnation(), sent, acked)
                  << std::endl;
        next_progress += 10;
      }
    }
    if (!e.disk_full) {
      server.Kill();
      std::cout << absl::StrFormat("soak: t=%.1f SIGKILL (kill %d)", elapsed(), server.kills())
                << std::endl;
      std::this_thread::sleep_for(milliseconds(static_cast<int>(e.restart_after_s * 1000)));
      if (!server.Start(seconds(60))) fail("restart", "uwb-server did not start again in 60 s");
      continue;
    }
    DiskEpisode episode{.at_s = elapsed()};
    const int64_t errors_before = disk_full_errors();
    absl::StatusOr<int64_t> ballast = disk.Fill();
    if (!ballast.ok()) {
      fail("disk-full", std::string(ballast.status().message()));
      continue;
    }
    episode.ballast_mib = *ballast / 1048576.0;
    const auto filled = Clock::now();
    auto since = [](Clock::time_point t) {
      return std::chrono::duration<double>(Clock::now() - t).count();
    };
    while (since(filled) < 15) {
      if (disk_full_errors() > errors_before || Serving(*health) == false) {
        episode.noticed_after_s = since(filled);
        break;
      }
      server.Watch();
      std::this_thread::sleep_for(milliseconds(200));
    }
    if (e.kill_while_full) {
      // A restart on a full disk: it may start (reads work) or exit and be started again.
      server.Kill();
      const int failed_before = server.failed_starts();
      const bool started = server.Start(seconds(static_cast<int>(e.hold_s) + 1));
      episode.killed = absl::StrCat(
          ", SIGKILLed while full (kill ", server.kills(),
          "): ", started ? "started again on the full disk" : "did not start on the full disk",
          " after ", server.failed_starts() - failed_before, " failed starts");
    } else {
      std::this_thread::sleep_for(milliseconds(static_cast<int>(e.hold_s * 1000)));
    }
    disk.Free();
    if (server.pid() <= 0 && !server.Start(seconds(60))) {
      fail("restart", "uwb-server did not start in 60 s after the disk was freed");
    }
    const auto freed = Clock::now();
    while (since(freed) < 30) {
      if (Serving(*health) == true) {
        episode.recovered_after_s = since(freed);
        break;
      }
      server.Watch();
      std::this_thread::sleep_for(milliseconds(200));
    }
    std::cout << absl::StrFormat(
                     "soak: t=%.1f disk-full episode %d: ballast %.1f MiB, noticed %s, held %.1f "
                     "s%s, serving again %s after freeing",
                     episode.at_s, episodes.size() + 1, episode.ballast_mib,
                     episode.noticed_after_s
                         ? absl::StrFormat("after %.1f s", *episode.noticed_after_s)
                         : std::string("never (15 s)"),
                     e.hold_s, episode.killed,
                     episode.recovered_after_s
                         ? absl::StrFormat("%.1f s", *episode.recovered_after_s)
                         : std::string("never (30 s)"))
              << std::endl;
    episodes.push_back(episode);
  }
  sleep_until(o.seconds);

  // The load goes on until every dashboard has been served by the last process (the watcher
  // needs fixes, so samples must still flow): a chaos event that ended late, or a slow machine,
  // leaves them less of the quiet stretch. One that is not served within 60 s is what the
  // dashboards check reports.
  if (server.pid() <= 0 && !server.Start(seconds(60))) fail("restart", "no server at the end");
  const int final_incarnation = server.incarnation();
  {
    auto reached = [&] {
      bool all = http_poller->counters().last_ok_incarnation == final_incarnation &&
                 watcher->counters().last_ok_incarnation == final_incarnation;
      for (auto& p : grpc_pollers)
        all = all && p->counters().last_ok_incarnation == final_incarnation;
      return all;
    };
    const auto deadline = Clock::now() + seconds(60);
    while (!reached() && Clock::now() < deadline) {
      server.Watch();
      std::this_thread::sleep_for(milliseconds(100));
    }
    if (elapsed() > o.seconds + 1) {
      std::cout << absl::StrFormat("soak: t=%.1f every dashboard served by the last process",
                                   elapsed())
                << std::endl;
    }
  }

  // Wind down: no new samples or jobs; every buffered sample acknowledged; jobs finished.
  std::cout << absl::StrFormat("soak: t=%.1f load stops; flushing the gateways", elapsed())
            << std::endl;
  calibration->Stop();
  for (auto& g : gateways) g->Stop();
  {
    std::atomic<int> closed{0};
    std::vector<std::string> close_errors(gateways.size());
    std::vector<std::thread> closers;
    for (size_t k = 0; k < gateways.size(); ++k) {
      closers.emplace_back([&, k] {
        const absl::Status status = gateways[k]->Close();
        if (!status.ok()) close_errors[k] = status.ToString();
        ++closed;
      });
    }
    const auto deadline = Clock::now() + seconds(120);
    while (closed < static_cast<int>(gateways.size()) && Clock::now() < deadline) {
      server.Watch();
      std::this_thread::sleep_for(milliseconds(100));
    }
    if (closed < static_cast<int>(gateways.size())) {
      fail("flush", "gateways still had unacknowledged batches 120 s after the load stopped");
      std::cout << "soak: server logs and database kept in " << work.string() << std::endl;
      std::_Exit(1);  // a GatewayStream that never drains cannot be destroyed
    }
    for (auto& t : closers) t.join();
    for (size_t k = 0; k < gateways.size(); ++k) {
      if (!close_errors[k].empty()) fail("flush", gateways[k]->id() + ": " + close_errors[k]);
    }
  }
  if (!WaitJobsFinal(connection("operator"), seconds(120))) {
    fail("jobs", "jobs still queued or running 120 s after the last one was started");
  }
  if (server.incarnation() != final_incarnation) {
    fail("restart", "the server restarted while the load wound down");
  }
  for (auto& p : grpc_pollers) p->Stop();
  http_poller->Stop();
  watcher->Stop();
  stop_sampler = true;
  sampler.join();
  const int stop_code = server.Stop(seconds(30));
  if (stop_code != 0) fail("clean-stop", absl::StrCat("SIGTERM: exit code ", stop_code));

  // Checks.
  int64_t sent = 0, acked = 0, repeated = 0, retries = 0, rejected = 0, full_errors = 0;
  for (auto& g : gateways) {
    sent += g->sent();
    acked += g->acked();
    repeated += g->repeated_acks();
    retries += g->retries();
    rejected += g->totals().rejected;
    full_errors += g->disk_full_errors();
  }
  const std::vector<int64_t> job_ids = calibration->job_ids();
  const StoredCounts stored = ReadDatabase(db_path, gateways, job_ids);
  if (!stored.error.empty()) fail("database", stored.error);
  if (acked != sent) fail("acked", absl::StrCat(sent, " sent, ", acked, " acknowledged"));
  if (stored.rows != acked || stored.duplicates || stored.acked_missing || stored.not_acked ||
      stored.foreign) {
    fail("exactly-once",
         absl::StrCat(stored.rows, " rows for ", acked,
                      " acknowledged samples: ", stored.duplicates, " duplicates, ",
                      stored.acked_missing, " acknowledged but missing, ", stored.not_acked,
                      " stored never acked, ", stored.foreign, " not sent by this run"));
  }
  if (repeated)
    fail("acks", absl::StrCat(repeated, " acks for seqs acknowledged before or never sent"));
  if (rejected) fail("rejections", absl::StrCat(rejected, " samples rejected"));
  if (!stored.jobs_not_final.empty() || stored.jobs_missing) {
    fail("jobs-final", absl::StrCat(stored.jobs_not_final.size(), " jobs not final (",
                                    absl::StrJoin(stored.jobs_not_final, ","), "), ",
                                    stored.jobs_missing, " started jobs missing"));
  }
  if (calibration->counters().started == 0) {
    fail("jobs", absl::StrCat("no calibration job was started (",
                              calibration->counters().start_failed.load(),
                              " starts failed: see 'calibration starts failed' below)"));
  }
  if (server.unexpected_exits()) {
    fail("crash", absl::StrCat(server.unexpected_exits(), " exits nobody asked for"));
  }
  int noticed = 0;
  for (const DiskEpisode& e : episodes) {
    noticed += e.noticed_after_s.has_value();
    if (!e.noticed_after_s) {
      fail("disk-full", absl::StrFormat("episode at t=%.1f: in 15 s neither health nor a gateway "
                                        "reported the full disk",
                                        e.at_s));
    }
    if (!e.recovered_after_s) {
      fail("disk-recovery",
           absl::StrFormat("episode at t=%.1f: not serving 30 s after the disk was freed", e.at_s));
    }
  }
  // Dashboards: each answered by the last server process.
  auto check_dashboard = [&](const std::string& name, const DashboardCounters& c) {
    if (c.last_ok_incarnation != final_incarnation) {
      fail("dashboards",
           absl::StrCat(name, ": last success from server process ", c.last_ok_incarnation.load(),
                        ", the last is ", final_incarnation, " (", c.ok.load(), " ok, ",
                        c.failed.load(), " failed)"));
    }
  };
  for (size_t k = 0; k < grpc_pollers.size(); ++k) {
    check_dashboard(absl::StrCat("grpc poller ", k), grpc_pollers[k]->counters());
  }
  check_dashboard("http poller", http_poller->counters());
  check_dashboard("watcher", watcher->counters());

  // Resources: warm-up (the first 3 s of each process) left out; medians of the first and the
  // last quarter of the samples.
  std::cout << "soak: server resources (t s, process, rss KiB, threads):" << std::endl;
  std::vector<const Resources*> warm;
  for (const Resources& r : resources) {
    std::cout << absl::StrFormat(
                     "t=%.1f incarnation=%d rss_kib=%d anon_kib=%d file_kib=%d shmem_kib=%d "
                     "threads=%d",
                     r.t_s, r.incarnation, r.status.rss_kib, r.status.anon_kib, r.status.file_kib,
                     r.status.shmem_kib, r.status.threads)
              << "\n";
    if (r.age_s >= 3) warm.push_back(&r);
  }
  std::vector<double> rss_first, rss_last, threads_first, threads_last;
  for (size_t k = 0; k < warm.size(); ++k) {
    if (4 * k < warm.size()) {
      rss_first.push_back(warm[k]->status.rss_kib);
      threads_first.push_back(warm[k]->status.threads);
    } else if (4 * k >= 3 * warm.size()) {
      rss_last.push_back(warm[k]->status.rss_kib);
      threads_last.push_back(warm[k]->status.threads);
    }
  }
  const double rss_a = Median(rss_first), rss_b = Median(rss_last);
  const double threads_a = Median(threads_first), threads_b = Median(threads_last);
  if (rss_first.empty() || rss_last.empty()) {
    fail("resources", absl::StrCat("only ", warm.size(), " samples after warm-up"));
  } else {
    if (rss_b > 1.5 * rss_a) {
      fail("rss", absl::StrFormat("last-quarter median %.0f KiB > 1.5 x first quarter's %.0f",
                                  rss_b, rss_a));
    }
    if (threads_b > threads_a + 4) {
      fail("threads", absl::StrFormat("last-quarter median %.0f > first quarter's %.0f + 4",
                                      threads_b, threads_a));
    }
  }
  const std::vector<std::string> reports = SanitizerReports(server.logs());
  if (!reports.empty()) {
    fail("sanitizer", absl::StrCat(reports.size(), " report lines, first: ", reports.front()));
  }

  std::map<std::string, int64_t> reasons;
  for (auto& g : gateways) {
    for (const auto& [reason, n] : g->retry_reasons()) reasons[reason] += n;
  }
  for (const auto& [reason, n] : reasons)
    std::cout << "soak: gateway retries: " << n << " x " << reason << "\n";
  for (const auto& [reason, n] : watcher->end_reasons()) {
    std::cout << "soak: watch streams ended: " << n << " x " << reason << "\n";
  }
  for (const auto& [reason, n] : calibration->start_failures()) {
    std::cout << "soak: calibration starts failed: " << n << " x " << reason << "\n";
  }
  const CalibrationCounters& jobs = calibration->counters();
  std::vector<std::string> job_states;
  for (const auto& [status, n] : stored.jobs_by_status)
    job_states.push_back(absl::StrCat(status, "=", n));
  // StrCat, not StrFormat: GCC does not check a format against its arguments.
  std::cout
      << absl::StrCat(
             "soak: summary seconds=", o.seconds, " seed=", o.seed, " kills=", server.kills(),
             " restarts=", server.restarts(), " unexpected_exits=", server.unexpected_exits(),
             " failed_starts=", server.failed_starts(), " disk_full_episodes=", episodes.size(),
             " (noticed ", noticed, ", gateway disk-full errors ", full_errors,
             ") samples_sent=", sent, " samples_acked=", acked, " samples_stored=", stored.rows,
             " duplicates=", stored.duplicates, " gateway_retries=", retries,
             " jobs_started=", jobs.started.load(), " jobs_start_failed=", jobs.start_failed.load(),
             " jobs_cancel_requests=", jobs.cancelled + jobs.cancel_refused, " jobs_in_db={",
             absl::StrJoin(job_states, ","),
             "} dashboards_ok=grpc:", grpc_pollers[0]->counters().ok.load(), ",",
             grpc_pollers[1]->counters().ok.load(), "/http:", http_poller->counters().ok.load(),
             "/watch:", watcher->counters().ok.load(), "(streams ", watcher->streams(),
             ") rss_kib_median_first_q=", rss_a, " last_q=", rss_b,
             " threads_median_first_q=", threads_a, " last_q=", threads_b, " result=",
             failures.empty() ? "PASS" : absl::StrCat("FAIL(", absl::StrJoin(failures, ","), ")"))
      << std::endl;
  if (!failures.empty()) {
    if (disk.mounted()) {  // keep the database for a look once the tmpfs is gone
      std::error_code ignored;
      for (const char* suffix : {"", "-wal", "-shm"}) {
        std::filesystem::copy_file(db_path + suffix, logs / absl::StrCat("uwb.db", suffix),
                                   ignored);
      }
    }
    return keep_and_exit(1);
  }
  disk.Unmount();
  std::error_code ignored;
  std::filesystem::remove_all(work, ignored);
  return 0;
}

}  // namespace
}  // namespace uwb::soak

int main(int argc, char** argv) {
  const uwb::soak::Options options = uwb::soak::ParseOptions(argc, argv);
  return uwb::soak::Run(options);
}
