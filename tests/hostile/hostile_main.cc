// hostile: the real uwb-server under every attack of attackers.h at once while honest clients
// work (issue 25). Eight gateways stream samples (their acknowledgement latency measured),
// dashboards poll over gRPC and HTTP, and a probe asks /healthz and gRPC health five times a
// second. First a baseline with honest traffic only, then the attack, then a recovery stretch;
// optionally the soak's chaos (SIGKILL and restart) during the attack. The server is started
// with 1024 descriptors, as a default system gives, so that the connection storm exhausts them.
// At the end, with the server stopped cleanly: the server never exited on its own, every
// acknowledged sample is stored exactly once, no honest gateway was refused a stream, the
// health probes were answered under attack, the honest acknowledgement p99 under attack stayed
// within bounds of the baseline's, the server's memory stayed within twice its warm value, no
// list reply exceeded its maximum, and every attack was real (the server counted its
// refusals). Exit 0 only then; otherwise 1 naming each failed check, the work folder kept.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <set>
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
#include "tests/hostile/attackers.h"
#include "tests/soak/server_supervisor.h"
#include "tests/soak/stored_counts.h"
#include "tests/soak/workload.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb::hostile {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using std::chrono::seconds;

struct Options {
  int seconds = 90;
  uint64_t seed = 1;
  std::string server_binary = UWB_SERVER_BINARY;
  std::string work_dir;
  double kill_min_s = 0, kill_max_s = 0;  // 0: no kills
  std::set<std::string> only;             // empty: every attacker
};

const char* Usage() {
  return "usage: hostile [--seconds N (90)] [--seed N (1)] [--server-binary PATH]\n"
         "               [--work-dir DIR (new /tmp/uwb-hostile.*)] [--kill-every MIN:MAX (off)]\n"
         "               [--only ATTACKER,... (all; a diagnosis: the checks that need the\n"
         "               others are skipped)]\n";
}

[[noreturn]] void BadFlag(const std::string& flag, const std::string& value,
                          const std::string& accepted) {
  std::cerr << "hostile: " << flag << " '" << value << "' is not accepted; expected " << accepted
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
      if (!absl::SimpleAtoi(value, &o.seconds) || o.seconds < 40 || o.seconds > 7 * 86400) {
        BadFlag(flag, value, "whole seconds, 40 to 604800");
      }
    } else if (flag == "--seed") {
      if (!absl::SimpleAtoi(value, &o.seed)) BadFlag(flag, value, "an unsigned integer");
    } else if (flag == "--server-binary") {
      if (access(value.c_str(), X_OK) != 0) BadFlag(flag, value, "an executable file");
      o.server_binary = value;
    } else if (flag == "--work-dir") {
      o.work_dir = value;
    } else if (flag == "--kill-every") {
      const std::vector<std::string> parts = absl::StrSplit(value, ':');
      if (parts.size() != 2 || !absl::SimpleAtod(parts[0], &o.kill_min_s) ||
          !absl::SimpleAtod(parts[1], &o.kill_max_s) || !(o.kill_min_s >= 5) ||
          !(o.kill_max_s >= o.kill_min_s)) {
        BadFlag(flag, value, "MIN:MAX seconds, 5 <= MIN <= MAX");
      }
    } else if (flag == "--only") {
      for (absl::string_view name : absl::StrSplit(value, ',')) o.only.insert(std::string(name));
    } else {
      BadFlag("flag", flag,
              "one of --seconds --seed --server-binary --work-dir --kill-every --only");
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
  return absl::StrCat("hostile-token-", who, "-0123456789");
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())))];
}

// Which stretch of the run a moment belongs to; warm-up and the time after a kill count to none.
enum Phase { kBaseline = 0, kAttack = 1, kRecovery = 2, kNone = 3 };

// Values observed per phase, thread-safe.
class PhaseSeries {
 public:
  void Add(Phase phase, double value) {
    if (phase == kNone) return;
    std::lock_guard lock(mu_);
    values_[phase].push_back(value);
  }
  std::vector<double> Of(Phase phase) const {
    std::lock_guard lock(mu_);
    return values_[phase];
  }

 private:
  mutable std::mutex mu_;
  std::vector<double> values_[3];
};

// One GET /healthz on a connection of its own, from the honest address; its latency, ms, or
// nullopt when no 200 came within 2 s.
std::optional<double> HttpHealth(int port) {
  const auto start = Clock::now();
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  timeval t{2, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &t, sizeof t);
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &t, sizeof t);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(port));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string reply;
  if (connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to) == 0) {
    const std::string request = "GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
    if (send(fd, request.data(), request.size(), MSG_NOSIGNAL) ==
        static_cast<ssize_t>(request.size())) {
      char buffer[1024];
      for (ssize_t n; (n = recv(fd, buffer, sizeof buffer, 0)) > 0;) reply.append(buffer, n);
    }
  }
  close(fd);
  if (reply.rfind("HTTP/1.1 200", 0) != 0) return std::nullopt;
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

std::optional<double> GrpcHealth(grpc::health::v1::Health::Stub& health) {
  const auto start = Clock::now();
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + seconds(2));
  grpc::health::v1::HealthCheckResponse response;
  if (!health.Check(&context, {}, &response).ok()) return std::nullopt;
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// GET /metrics as the viewer: the samples of the families the summary prints, "name{labels}"
// -> value; empty when the server did not answer.
std::map<std::string, double> ScrapeMetrics(int port, const std::string& token) {
  std::map<std::string, double> out;
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  timeval t{10, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &t, sizeof t);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(port));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string reply;
  if (connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to) == 0) {
    const std::string request =
        absl::StrCat("GET /metrics HTTP/1.1\r\nHost: x\r\nAuthorization: ", "Bearer ", token,
                     "\r\nConnection: close\r\n\r\n");
    send(fd, request.data(), request.size(), MSG_NOSIGNAL);
    char buffer[16384];
    for (ssize_t n; (n = recv(fd, buffer, sizeof buffer, 0)) > 0;) reply.append(buffer, n);
  }
  close(fd);
  for (absl::string_view line : absl::StrSplit(reply, '\n')) {
    if (!absl::StartsWith(line, "uwb_http_") && !absl::StartsWith(line, "uwb_accept") &&
        !absl::StartsWith(line, "uwb_connections") && !absl::StartsWith(line, "uwb_streams") &&
        !absl::StartsWith(line, "uwb_grpc_connections") && !absl::StartsWith(line, "uwb_sqlite_")) {
      continue;
    }
    const size_t space = line.rfind(' ');
    double value = 0;
    if (space != absl::string_view::npos && absl::SimpleAtod(line.substr(space + 1), &value)) {
      out[std::string(line.substr(0, space))] = value;
    }
  }
  return out;
}

// 100 zones of 1000 vertices each, far from the site (no fix falls in them): the largest page
// of GET /api/v1/zones, about 2.8 MB.
bool CreateBigZones(const client::Connection& operator_connection, std::string* error) {
  auto fleet = v1::Fleet::NewStub(*client::MakeChannel(operator_connection));
  for (int z = 0; z < 100; ++z) {
    v1::CreateZoneRequest request;
    v1::Zone& zone = *request.mutable_zone();
    zone.set_id(absl::StrCat("far-zone-", z));
    for (int k = 0; k < 1000; ++k) {
      const double angle = 2 * M_PI * k / 1000;
      v1::Vertex* p = zone.add_polygon();
      p->set_x_m(1000 + 10 * z + 4 * std::cos(angle));
      p->set_y_m(1000 + 4 * std::sin(angle));
    }
    grpc::ClientContext context;
    client::AttachToken(operator_connection, context);
    context.set_deadline(std::chrono::system_clock::now() + seconds(10));
    v1::Zone created;
    if (grpc::Status s = fleet->CreateZone(&context, request, &created); !s.ok()) {
      *error = absl::StrCat("CreateZone ", zone.id(), ": ", s.error_message());
      return false;
    }
  }
  return true;
}

int Run(const Options& o) {
  const auto t0 = Clock::now();
  auto elapsed = [t0] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  std::mt19937_64 rng(o.seed);
  // The storm needs thousands of descriptors of its own.
  rlimit files{};
  getrlimit(RLIMIT_NOFILE, &files);
  files.rlim_cur = files.rlim_max;
  setrlimit(RLIMIT_NOFILE, &files);

  std::filesystem::path work = o.work_dir;
  if (work.empty()) {
    std::string pattern = "/tmp/uwb-hostile.XXXXXX";
    if (mkdtemp(pattern.data()) == nullptr) {
      std::perror("hostile: mkdtemp");
      return 1;
    }
    work = pattern;
  }
  const std::filesystem::path logs = work / "logs";
  std::filesystem::create_directories(logs);
  std::filesystem::create_directories(work / "db");
  const double baseline_s = std::clamp(o.seconds / 6.0, 15.0, 60.0), recovery_s = 10;
  const double attack_start = baseline_s, attack_end = o.seconds - recovery_s;
  std::cout << absl::StrFormat(
                   "hostile: seed=%d seconds=%d (baseline %.0f s, attack %.0f s, recovery %.0f "
                   "s) work=%s server=%s",
                   o.seed, o.seconds, baseline_s, attack_end - attack_start, recovery_s,
                   work.string(), o.server_binary)
            << std::endl;

  constexpr int kGateways = 8;
  sim::SiteParams site;
  site.anchors = 8;
  site.tags = kGateways;
  site.three_d = true;
  site.anchor_samples_min = site.anchor_samples_max = 30;
  site.duration_s = 120;
  const sim::Simulation simulation = sim::SimulateSite(site, {}, {}, o.seed);
  std::vector<std::vector<RangingSample>> per_gateway(kGateways);
  size_t anchor_turn = 0;
  for (const RangingSample& s : simulation.samples) {
    const std::string& tag = s.initiator[0] == 'T' ? s.initiator : s.responder;
    size_t k = tag[0] == 'T' ? std::stoul(tag.substr(1)) : anchor_turn++ % kGateways;
    per_gateway[k].push_back(s);
  }
  const int64_t span_ns =
      *simulation.samples.back().time_ns - *simulation.samples.front().time_ns + 1'000'000'000;

  const std::filesystem::path tokens = work / "tokens.txt";
  {
    std::ofstream out(tokens);
    out << "operator " << Token("operator") << " hostile-operator\n"
        << "viewer " << Token("viewer") << " hostile-viewer\n"
        << "gateway " << Token("hoarder") << " gw-hoarder\n";
    for (int k = 0; k < kGateways; ++k) {
      out << "gateway " << Token(absl::StrCat("gw-", k)) << " gw-" << k << "\n";
    }
  }
  std::filesystem::permissions(
      tokens, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  const int port = FreeLoopbackPort();
  int http_port = FreeLoopbackPort();
  while (http_port == port) http_port = FreeLoopbackPort();
  const std::string address = absl::StrCat("127.0.0.1:", port);
  const std::string db_path = (work / "db" / "uwb.db").string();
  soak::ServerSupervisor server(
      o.server_binary,
      {"--listen", address, "--http-listen", absl::StrCat("127.0.0.1:", http_port), "--db", db_path,
       "--auth-tokens", tokens.string(), "--shutdown-grace-s", "5"},
      logs);
  server.set_open_files_limit(1024);
  std::vector<std::string> failures;
  auto fail = [&](const std::string& check, const std::string& detail) {
    failures.push_back(check);
    std::cout << "FAIL " << check << ": " << detail << std::endl;
  };
  auto keep_and_exit = [&](int code) {
    std::cout << "hostile: server logs and database kept in " << work.string() << std::endl;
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
  if (std::string error; !soak::RegisterDevices(connection("operator"), simulation, &error) ||
                         !CreateBigZones(connection("operator"), &error)) {
    fail("setup", error);
    return keep_and_exit(1);
  }

  // Kills (with --kill-every) during the attack only; a stretch after each is left out of the
  // latency and health figures (the restart is the soak's to judge, not an attack's effect).
  std::vector<double> kills;
  if (o.kill_min_s > 0) {
    for (double t =
             attack_start + std::uniform_real_distribution<>(o.kill_min_s, o.kill_max_s)(rng);
         t < attack_end - 20;
         t += std::uniform_real_distribution<>(o.kill_min_s, o.kill_max_s)(rng)) {
      kills.push_back(t);
    }
  }
  std::mutex kills_mu;
  std::vector<double> killed_at;
  auto phase_at = [&](double t) {
    {
      std::lock_guard lock(kills_mu);
      for (double k : killed_at) {
        if (t >= k && t < k + 20) return kNone;
      }
    }
    if (t < 5) return kNone;  // warm-up
    if (t < attack_start) return kBaseline;
    if (t < attack_end) return kAttack;
    return kRecovery;
  };

  // Honest load.
  // own_kib: the resident set less SQLite's heap, whose page caches grow with the database up to
  // their configured size whatever the traffic (the writer's alone to 64 MiB).
  PhaseSeries ack_ms, http_health_ms, grpc_health_ms, anon_kib, rss_kib, own_kib;
  std::atomic<int64_t> probes[3][2] = {};  // [phase][http, grpc] failures
  std::atomic<int64_t> probes_total[3] = {};
  const soak::Incarnation incarnation = [&server] { return server.incarnation(); };
  std::vector<std::unique_ptr<soak::Gateway>> gateways;
  for (int k = 0; k < kGateways; ++k) {
    const std::string id = absl::StrCat("gw-", k);
    gateways.push_back(
        std::make_unique<soak::Gateway>(connection(id), id, per_gateway[k], span_ns, 100));
    gateways.back()->OnAckLatency([&](double ms) { ack_ms.Add(phase_at(elapsed()), ms); });
  }
  for (auto& g : gateways) g->Start();
  auto grpc_poller =
      std::make_unique<soak::GrpcPoller>(connection("viewer"), incarnation, milliseconds(500));
  auto http_poller = std::make_unique<soak::HttpPoller>(http_port, Token("viewer"), incarnation,
                                                        milliseconds(700));
  std::atomic<bool> stop_probes{false};
  std::thread prober([&] {
    auto health = grpc::health::v1::Health::NewStub(*client::MakeChannel(connection("viewer")));
    while (!stop_probes) {
      const Phase phase = phase_at(elapsed());
      const std::optional<double> h = HttpHealth(http_port);
      const std::optional<double> g = GrpcHealth(*health);
      if (phase != kNone) {
        ++probes_total[phase];
        if (!h) ++probes[phase][0];
        if (!g) ++probes[phase][1];
      }
      if (h) http_health_ms.Add(phase, *h);
      if (g) grpc_health_ms.Add(phase, *g);
      std::this_thread::sleep_for(milliseconds(200));
    }
  });
  std::vector<std::string> rss_series;
  std::thread sampler([&] {
    int last_incarnation = 0;
    double incarnation_start = 0;
    for (double next = 0; !stop_probes; std::this_thread::sleep_for(milliseconds(100))) {
      if (elapsed() < next) continue;
      next += 1;
      const pid_t pid = server.pid();
      if (pid <= 0) continue;
      if (server.incarnation() != last_incarnation) {
        last_incarnation = server.incarnation();
        incarnation_start = elapsed();
      }
      std::optional<soak::ProcStatus> s = soak::ReadProcStatus(pid);
      if (!s || elapsed() - incarnation_start < 5) continue;
      const auto metrics = ScrapeMetrics(http_port, Token("viewer"));
      const auto sqlite = metrics.find("uwb_sqlite_memory_bytes");
      if (sqlite == metrics.end()) continue;  // not answered: no figure this second
      const double own = static_cast<double>(s->rss_kib) - sqlite->second / 1024;
      const Phase phase = phase_at(elapsed());
      anon_kib.Add(phase, static_cast<double>(s->anon_kib));
      rss_kib.Add(phase, static_cast<double>(s->rss_kib));
      own_kib.Add(phase, own);
      if (static_cast<int>(elapsed()) % 10 == 0) {
        rss_series.push_back(absl::StrFormat("t=%.0f:%d/%d/%.0f/%d", elapsed(), s->rss_kib,
                                             s->anon_kib, sqlite->second / 1024, s->threads));
      }
    }
  });

  const Targets targets{http_port,        port, Token("viewer"), Token("operator"),
                        Token("hoarder"), "T0"};
  std::vector<std::unique_ptr<Attacker>> attackers = MakeAttackers(targets);
  if (!o.only.empty()) {
    std::erase_if(attackers, [&](const auto& a) { return o.only.count(a->name()) == 0; });
  }
  auto sleep_until = [&](double t_s) {
    while (elapsed() < t_s) {
      server.Watch();
      std::this_thread::sleep_for(milliseconds(100));
    }
  };
  double next_progress = 10;
  auto progress_until = [&](double t_s) {
    while (elapsed() < t_s) {
      sleep_until(std::min(t_s, next_progress));
      if (elapsed() >= next_progress) {
        int64_t sent = 0, acked = 0;
        for (auto& g : gateways) sent += g->sent(), acked += g->acked();
        std::cout << absl::StrFormat("hostile: t=%.0f incarnation=%d sent=%d acked=%d", elapsed(),
                                     server.incarnation(), sent, acked)
                  << std::endl;
        next_progress += o.seconds > 600 ? 60 : 10;
      }
    }
  };
  progress_until(attack_start);
  std::cout << absl::StrFormat("hostile: t=%.1f the attack starts (%d attackers)", elapsed(),
                               attackers.size())
            << std::endl;
  for (auto& a : attackers) a->Start();
  for (double k : kills) {
    progress_until(k);
    {
      std::lock_guard lock(kills_mu);
      killed_at.push_back(elapsed());
    }
    server.Kill();
    std::cout << absl::StrFormat("hostile: t=%.1f SIGKILL (kill %d)", elapsed(), server.kills())
              << std::endl;
    if (!server.Start(seconds(60))) fail("restart", "uwb-server did not start again in 60 s");
  }
  progress_until(attack_end);
  const std::map<std::string, double> metrics = ScrapeMetrics(http_port, Token("viewer"));
  for (auto& a : attackers) a->Stop();
  std::cout << absl::StrFormat("hostile: t=%.1f the attack stops", elapsed()) << std::endl;
  progress_until(o.seconds);

  // Wind down: every buffered sample acknowledged, then a clean stop.
  if (server.pid() <= 0 && !server.Start(seconds(60))) fail("restart", "no server at the end");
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
      std::cout << "hostile: server logs and database kept in " << work.string() << std::endl;
      std::_Exit(1);  // a GatewayStream that never drains cannot be destroyed
    }
    for (auto& t : closers) t.join();
    for (size_t k = 0; k < gateways.size(); ++k) {
      if (!close_errors[k].empty()) fail("flush", gateways[k]->id() + ": " + close_errors[k]);
    }
  }
  grpc_poller->Stop();
  http_poller->Stop();
  stop_probes = true;
  prober.join();
  sampler.join();
  const int stop_code = server.Stop(seconds(30));
  if (stop_code != 0) fail("clean-stop", absl::StrCat("SIGTERM: exit code ", stop_code));

  // Checks.
  if (server.unexpected_exits()) {
    fail("crash", absl::StrCat(server.unexpected_exits(), " exits nobody asked for"));
  }
  int64_t sent = 0, acked = 0, locked_out = 0;
  for (auto& g : gateways) {
    sent += g->sent();
    acked += g->acked();
    for (const auto& [reason, n] : g->retry_reasons()) {
      if (reason.find("RESOURCE_EXHAUSTED") != std::string::npos) locked_out += n;
    }
  }
  const soak::StoredCounts stored = soak::ReadDatabase(db_path, gateways, {});
  if (!stored.error.empty()) fail("database", stored.error);
  if (acked != sent) fail("acked", absl::StrCat(sent, " sent, ", acked, " acknowledged"));
  if (stored.rows != acked || stored.duplicates || stored.acked_missing || stored.foreign) {
    fail("exactly-once", absl::StrCat(stored.rows, " rows for ", acked, " acknowledged samples: ",
                                      stored.duplicates, " duplicates, ", stored.acked_missing,
                                      " acknowledged but missing, ", stored.foreign, " foreign"));
  }
  if (locked_out) fail("lockout", absl::StrCat(locked_out, " honest streams RESOURCE_EXHAUSTED"));

  const auto p = [](const PhaseSeries& s, Phase phase, double q) {
    return Percentile(s.Of(phase), q);
  };
  const double ack_p99_base = p(ack_ms, kBaseline, 0.99), ack_p99_attack = p(ack_ms, kAttack, 0.99);
  if (ack_ms.Of(kAttack).empty()) fail("acks", "no sample was acknowledged during the attack");
  if (ack_p99_attack > std::max(5 * ack_p99_base, ack_p99_base + 1000)) {
    fail("ack-latency", absl::StrFormat("p99 %.0f ms under attack vs %.0f ms without",
                                        ack_p99_attack, ack_p99_base));
  }
  for (int which = 0; which < 2; ++which) {
    const int64_t failed = probes[kAttack][which], total = probes_total[kAttack];
    if (total == 0 || failed * 100 > total) {
      fail("health", absl::StrCat(which == 0 ? "/healthz" : "gRPC health", ": ", failed, " of ",
                                  total, " probes under attack unanswered in 2 s"));
    }
  }
  // The resident set less SQLite's caches, against twice its warm value plus what the
  // connections the server's limits let an attacker hold may cost (about 40 KiB each: gRPC's
  // share of 1024 descriptors and the HTTP listener's quarter): bounded by configuration, not by
  // how long or how hard the attack goes on.
  constexpr double kConnectionKib = 40, kConnectionsAllowed = 640 + 256;
  const double warm = Percentile(own_kib.Of(kBaseline), 0.5);
  const double bound = 2 * warm + kConnectionKib * kConnectionsAllowed;
  const double warm_rss = Percentile(rss_kib.Of(kBaseline), 0.5);
  double worst = 0, worst_rss = 0, worst_anon = 0;
  for (Phase phase : {kAttack, kRecovery}) {
    for (double v : own_kib.Of(phase)) worst = std::max(worst, v);
    for (double v : rss_kib.Of(phase)) worst_rss = std::max(worst_rss, v);
    for (double v : anon_kib.Of(phase)) worst_anon = std::max(worst_anon, v);
  }
  if (warm <= 0 || worst > bound) {
    fail("memory", absl::StrFormat("RSS less SQLite's caches peaked at %.0f KiB: over %.0f KiB "
                                   "(twice its warm %.0f KiB, plus %.0f connections' worth)",
                                   worst, bound, warm, kConnectionsAllowed));
  }
  // Growth: over a long attack (10 minutes or more; a short one is mostly the server warming
  // up: its heaps and SQLite's caches fill for minutes under honest load alone) the median of
  // the attack's last third may not exceed its first third's by more than a quarter.
  const std::vector<double> attack_own = own_kib.Of(kAttack);
  const size_t third = attack_own.size() / 3;
  const double first_third =
      third ? Percentile({attack_own.begin(), attack_own.begin() + third}, 0.5) : 0;
  const double last_third =
      third ? Percentile({attack_own.end() - third, attack_own.end()}, 0.5) : 0;
  if (attack_end - attack_start >= 600 && last_third > 1.25 * first_third) {
    fail("memory-growth", absl::StrFormat("the attack's last third held %.0f KiB (median), its "
                                          "first %.0f KiB",
                                          last_third, first_third));
  }
  std::map<std::string, int64_t> largest;
  for (auto& a : attackers) {
    for (const auto& [route, n] : a->largest_replies()) largest[route] = n;
  }
  const std::map<std::string, int64_t> item_limits = {{"zones_items", 100},
                                                      {"track_items", 10000},
                                                      {"devices_items", 1000},
                                                      {"jobs_items", 1000},
                                                      {"zone_events_items", 10000}};
  for (const auto& [route, limit] : item_limits) {
    if (largest.count(route) && largest[route] > limit) {
      fail("list-bounds", absl::StrCat(route, " ", largest[route], " > ", limit));
    }
  }
  const auto metric = [&](const std::string& name) {
    const auto it = metrics.find(name);
    return it == metrics.end() ? 0.0 : it->second;
  };
  // Slow heads end at their deadline, or sooner as the longest waiting when the listener is full.
  if (kills.empty() && o.only.empty() &&
      metric("uwb_http_connections_dropped_total{reason=\"header_timeout\"}") +
              metric("uwb_http_connections_dropped_total{reason=\"overload\"}") <=
          0) {
    fail("attack-real", "no slow head was dropped");
  }
  // A slow body is dropped 30 s after its head (--http-body-timeout-s): in an attack that long.
  if (kills.empty() && o.only.empty() && attack_end - attack_start > 32 &&
      metric("uwb_http_connections_dropped_total{reason=\"body_timeout\"}") <= 0) {
    fail("attack-real", "no slow body was dropped");
  }
  for (const char* name : {"uwb_http_connections_refused_total{reason=\"client_limit\"}",
                           "uwb_http_requests_rejected_total{reason=\"body_too_large\"}",
                           "uwb_http_requests_rejected_total{reason=\"malformed\"}"}) {
    if (kills.empty() && o.only.empty() && metric(name) <= 0) {
      fail("attack-real", absl::StrCat(name, " is 0"));
    }
  }
  std::map<std::string, int64_t> hoarder;
  for (auto& a : attackers) {
    if (a->name() == "stream_hoarder") hoarder = a->outcomes();
  }
  if (o.only.empty() && hoarder["ended_8"] == 0) {
    fail("attack-real", "the hoarder was never refused a stream");
  }
  const std::vector<std::string> reports = soak::SanitizerReports(server.logs());
  if (!reports.empty()) fail("sanitizer", reports.front());

  // Figures.
  for (auto& a : attackers) {
    std::vector<std::string> parts;
    for (const auto& [outcome, n] : a->outcomes()) parts.push_back(absl::StrCat(outcome, "=", n));
    std::cout << "hostile: attacker " << a->name() << ": " << absl::StrJoin(parts, " ") << "\n";
  }
  for (const auto& [name, value] : metrics) {
    if (value != 0) std::cout << "hostile: server " << name << " " << value << "\n";
  }
  std::vector<std::string> sizes;
  for (const auto& [route, n] : largest) sizes.push_back(absl::StrCat(route, "=", n));
  std::cout << "hostile: largest list replies: " << absl::StrJoin(sizes, " ") << "\n";
  std::cout << "hostile: rss/anon/sqlite KiB and threads every 10 s: "
            << absl::StrJoin(rss_series, " ") << "\n";
  std::cout << absl::StrFormat(
                   "hostile: summary seconds=%d seed=%d kills=%d unexpected_exits=%d sent=%d "
                   "acked=%d stored=%d ack_ms_p50/p99 baseline=%.1f/%.1f attack=%.1f/%.1f "
                   "recovery=%.1f/%.1f healthz_ms_p99 baseline=%.1f attack=%.1f "
                   "grpc_health_ms_p99 baseline=%.1f attack=%.1f probes_unanswered_attack=%d/%d "
                   "of %d rss_less_sqlite_kib warm=%.0f peak=%.0f (%.2fx, bound %.0f) "
                   "attack_thirds_median "
                   "first=%.0f last=%.0f rss_kib warm=%.0f peak=%.0f anon_kib_peak=%.0f result=%s",
                   o.seconds, o.seed, server.kills(), server.unexpected_exits(), sent, acked,
                   stored.rows, p(ack_ms, kBaseline, 0.5), ack_p99_base, p(ack_ms, kAttack, 0.5),
                   ack_p99_attack, p(ack_ms, kRecovery, 0.5), p(ack_ms, kRecovery, 0.99),
                   p(http_health_ms, kBaseline, 0.99), p(http_health_ms, kAttack, 0.99),
                   p(grpc_health_ms, kBaseline, 0.99), p(grpc_health_ms, kAttack, 0.99),
                   probes[kAttack][0].load(), probes[kAttack][1].load(),
                   probes_total[kAttack].load(), warm, worst, warm > 0 ? worst / warm : 0, bound,
                   first_third, last_third, warm_rss, worst_rss, worst_anon,
                   failures.empty() ? "PASS"
                                    : absl::StrCat("FAIL(", absl::StrJoin(failures, ","), ")"))
            << std::endl;
  if (!failures.empty()) return keep_and_exit(1);
  std::error_code ignored;
  std::filesystem::remove_all(work, ignored);
  return 0;
}

}  // namespace
}  // namespace uwb::hostile

int main(int argc, char** argv) {
  return uwb::hostile::Run(uwb::hostile::ParseOptions(argc, argv));
}
