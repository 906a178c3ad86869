// End-to-end ingest (acknowledged = committed) through a uwb-server child process, from 1 and
// from 8 concurrent gateway streams with batches of 500, against the same samples written
// through the storage layer alone in the same run (the ratio's baseline). Prints samples/s,
// ack latency p50/p99 and the server's peak RSS. The three runs are repeated `--reps` times in
// turn and the best of each is kept (the machine is shared: noise only slows a run down).
//   usage: ingest_bench [--samples N] [--durability normal|full] [--reps R]
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/connection.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "server/wire/sample_convert.h"
#include "storage/store.h"
#include "tests/bench/bench_util.h"
#include "uwb/v1/ingest.grpc.pb.h"

namespace uwb {
namespace {

using bench::Clock;
using bench::Seconds;
constexpr int kBatch = 500;
// The gateway client's own window: what a real gateway keeps unacknowledged.
const int kInFlight = client::GatewayOptions{}.max_in_flight;

std::vector<RangingSample> MakeSamples(int64_t n) {
  sim::JigParams jig;
  jig.devices = 10;  // 45 pairs
  jig.samples_per_pair = static_cast<int>((n + 44) / 45);
  std::vector<RangingSample> s = sim::SimulateJig(jig, {}, {}, 5).samples;
  s.resize(n);
  return s;
}

// Baseline: the same samples through Store::Submit, batches of 500, everything in flight.
double StorageOnlyRate(const std::vector<RangingSample>& samples, const std::string& path,
                       storage::Durability durability) {
  storage::StoreOptions options;
  options.path = path;
  options.durability = durability;
  auto store = storage::Store::Open(options);
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", std::string(store.status().message()).c_str());
    std::exit(1);
  }
  std::atomic<int64_t> inserted{0};
  const auto start = Clock::now();
  for (size_t k = 0; k < samples.size(); k += kBatch) {
    storage::IngestBatch batch;
    batch.gateway = "gw-0";
    batch.samples.assign(samples.begin() + k,
                         samples.begin() + std::min(samples.size(), k + kBatch));
    for (RangingSample& s : batch.samples) s.gateway = batch.gateway;
    const absl::Status queued =
        (*store)->Submit(std::move(batch), [&inserted](absl::StatusOr<storage::IngestResult> r) {
          if (r.ok()) inserted += r->inserted;
        });
    if (!queued.ok()) {
      std::fprintf(stderr, "submit: %s\n", std::string(queued.message()).c_str());
      std::exit(1);
    }
  }
  (void)(*store)->Flush();
  if (inserted != static_cast<int64_t>(samples.size())) {
    std::fprintf(stderr, "baseline stored %lld of %zu\n", static_cast<long long>(inserted.load()),
                 samples.size());
    std::exit(1);
  }
  return samples.size() / Seconds(Clock::now() - start);
}

pid_t StartServer(int port, const std::string& db, const std::string& durability) {
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string listen = absl::StrCat("127.0.0.1:", port);
    execl(UWB_SERVER_BINARY, "uwb-server", "--listen", listen.c_str(), "--db", db.c_str(),
          "--durability", durability.c_str(), "--insecure-no-auth", "--log-level", "warn",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  client::Connection c;
  c.server = absl::StrCat("127.0.0.1:", port);
  for (int attempt = 0; attempt < 200; ++attempt) {
    auto stub = grpc::health::v1::Health::NewStub(*client::MakeChannel(c));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
    grpc::health::v1::HealthCheckResponse response;
    if (stub->Check(&context, {}, &response).ok()) return pid;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::fprintf(stderr, "server did not start\n");
  std::exit(1);
}

int64_t PeakRssKiB(pid_t pid) {
  std::ifstream status(absl::StrCat("/proc/", pid, "/status"));
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stoll(line.substr(6));
  }
  return -1;
}

// One gateway stream: sends its batches with at most kInFlight unacknowledged and records each
// batch's send -> ack latency.
void RunStream(const client::Connection& c, const std::vector<v1::SampleBatch>& batches,
               std::vector<double>& latencies_ms) {
  auto stub = v1::Ingest::NewStub(*client::MakeChannel(c));
  grpc::ClientContext context;
  auto stream = stub->StreamSamples(&context);
  std::vector<Clock::time_point> sent_at(batches.size());
  std::mutex mu;
  std::condition_variable cv;
  size_t acked = 0;
  std::thread reader([&] {
    v1::BatchAck ack;
    while (stream->Read(&ack)) {
      const auto now = Clock::now();
      std::lock_guard lock(mu);
      latencies_ms.push_back(1e3 * Seconds(now - sent_at[acked]));
      ++acked;
      cv.notify_all();
    }
  });
  for (size_t k = 0; k < batches.size(); ++k) {
    {
      std::unique_lock lock(mu);
      cv.wait(lock, [&] { return k - acked < static_cast<size_t>(kInFlight); });
      sent_at[k] = Clock::now();
    }
    if (!stream->Write(batches[k])) break;
  }
  stream->WritesDone();
  reader.join();
  const grpc::Status status = stream->Finish();
  if (!status.ok() || acked != batches.size()) {
    std::fprintf(stderr, "stream failed: %s (%zu of %zu acked)\n", status.error_message().c_str(),
                 acked, batches.size());
    std::exit(1);
  }
}

struct EndToEnd {
  double rate = 0, p50_ms = 0, p99_ms = 0;
  int64_t server_peak_rss_kib = 0;
};

EndToEnd RunEndToEnd(const std::vector<RangingSample>& samples, int streams, const std::string& db,
                     const std::string& durability) {
  // Prebuilt messages: a real gateway has its own CPU; here client and server share two cores.
  std::vector<std::vector<v1::SampleBatch>> per_stream(streams);
  for (size_t k = 0, b = 0; k < samples.size(); k += kBatch, ++b) {
    const int s = static_cast<int>(b % streams);
    v1::SampleBatch& batch = per_stream[s].emplace_back();
    batch.set_gateway_id(absl::StrCat("gw-", s));
    batch.set_batch_seq(per_stream[s].size());
    for (size_t j = k; j < std::min(samples.size(), k + kBatch); ++j) {
      wire::SampleToProto(samples[j], batch.add_samples());
    }
  }
  const int port = 20000 + getpid() % 20000;
  const pid_t server = StartServer(port, db, durability);
  client::Connection c;
  c.server = absl::StrCat("127.0.0.1:", port);
  std::vector<std::vector<double>> latencies(streams);
  const auto start = Clock::now();
  std::vector<std::thread> threads;
  for (int s = 0; s < streams; ++s) {
    threads.emplace_back([&, s] { RunStream(c, per_stream[s], latencies[s]); });
  }
  for (std::thread& t : threads) t.join();
  EndToEnd out;
  out.rate = samples.size() / Seconds(Clock::now() - start);
  out.server_peak_rss_kib = PeakRssKiB(server);
  kill(server, SIGTERM);
  waitpid(server, nullptr, 0);
  std::vector<double> all;
  for (const auto& l : latencies) all.insert(all.end(), l.begin(), l.end());
  std::sort(all.begin(), all.end());
  out.p50_ms = all[all.size() / 2];
  out.p99_ms = all[std::min(all.size() - 1, all.size() * 99 / 100)];
  return out;
}

}  // namespace
}  // namespace uwb

int main(int argc, char** argv) {
  int64_t n = 400000;
  int reps = 3;
  std::string durability = "normal";
  for (int k = 1; k + 1 < argc; k += 2) {
    if (std::string(argv[k]) == "--samples") n = std::stoll(argv[k + 1]);
    if (std::string(argv[k]) == "--durability") durability = argv[k + 1];
    if (std::string(argv[k]) == "--reps") reps = std::max(1, std::stoi(argv[k + 1]));
  }
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / absl::StrCat("ingest-bench-", getpid());
  std::filesystem::create_directories(dir);
  const std::vector<uwb::RangingSample> samples = uwb::MakeSamples(n);
  const auto mode =
      durability == "full" ? uwb::storage::Durability::kFull : uwb::storage::Durability::kNormal;
  std::printf(
      "ingest of %lld samples, batches of %d, %d in flight per stream, synchronous=%s, "
      "best of %d\n",
      static_cast<long long>(n), uwb::kBatch, uwb::kInFlight, durability.c_str(), reps);
  auto remove_db = [](const std::string& db) {
    for (const char* suffix : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(db + suffix);
  };
  double baseline = 0;
  uwb::EndToEnd best[2];
  for (int rep = 0; rep < reps; ++rep) {
    const std::string db = (dir / absl::StrCat("baseline-", rep, ".db")).string();
    baseline = std::max(baseline, uwb::StorageOnlyRate(samples, db, mode));
    remove_db(db);
    for (int k = 0; k < 2; ++k) {
      const int streams = k == 0 ? 1 : 8;
      const std::string e2e_db = (dir / absl::StrCat("e2e-", streams, ".db")).string();
      const uwb::EndToEnd e = uwb::RunEndToEnd(samples, streams, e2e_db, durability);
      remove_db(e2e_db);
      if (e.rate > best[k].rate) best[k] = e;
    }
  }
  std::printf("%-26s %10.0f samples/s\n", "storage layer alone", baseline);
  for (int k = 0; k < 2; ++k) {
    const uwb::EndToEnd& e = best[k];
    std::printf(
        "%-26s %10.0f samples/s = %.2fx storage  ack p50 %.1f ms  p99 %.1f ms  "
        "server peak RSS %.1f MiB\n",
        absl::StrCat("end to end, ", k == 0 ? 1 : 8, " stream(s)").c_str(), e.rate,
        e.rate / baseline, e.p50_ms, e.p99_ms, e.server_peak_rss_kib / 1024.0);
  }
  std::printf(
      "  targets: >= 200000 samples/s from one stream: %s; >= 0.8x storage from 1 and 8 "
      "streams: %s\n",
      best[0].rate >= 200000 ? "met" : "MISSED",
      std::min(best[0].rate, best[1].rate) >= 0.8 * baseline ? "met" : "MISSED");
  std::filesystem::remove_all(dir);
  return 0;
}
