// Fleet calibration end to end through SQLite: 100 devices, all 4950 pairs, 1000 samples per
// pair (~5 M samples) are stored through the store's writer, then each method reads them back
// from the database (the job runner's LoadDataset) and solves. Prints read and solve times and
// peak RSS per stage; the baseline measured in the same run is the bare chunked scan of the
// same rows (the least any calibration must read). Timing is printed, never asserted.
//   usage: calibration_e2e_bench [--devices N] [--samples N] [--dir PATH]
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <utility>

#include "absl/strings/str_cat.h"
#include "server/core/calibration/calibration.h"
#include "server/jobs/dataset_feed.h"
#include "storage/store.h"
#include "tests/bench/bench_util.h"
#include "tests/calibration/synthetic_fleet.h"

namespace uwb {
namespace {

using bench::Clock;
using bench::PeakRssMiB;
double Seconds(Clock::time_point start) { return bench::SecondsSince(start); }

// Resident memory now, MiB: anonymous (heap: what the process holds) and file-backed (the
// database pages SQLite maps for reading, which the kernel may drop at any time).
std::pair<double, double> RssNowMiB() {
  std::ifstream status("/proc/self/status");
  double anon = 0, file = 0;
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("RssAnon:", 0) == 0) anon = std::stod(line.substr(8)) / 1024;
    if (line.rfind("RssFile:", 0) == 0) file = std::stod(line.substr(8)) / 1024;
  }
  return {anon, file};
}

// Six timestamps that give the generated intervals, on free-running 40-bit counters.
DsTwrTimestamps Stamps(const DsTwrIntervals& i, uint64_t a_clock, uint64_t b_clock) {
  DsTwrTimestamps t;
  t.poll_tx = a_clock & kTimestampMask;
  t.poll_rx = b_clock & kTimestampMask;
  t.resp_tx = AddTicks(t.poll_rx, i.reply1);
  t.resp_rx = AddTicks(t.poll_tx, i.round1);
  t.final_tx = AddTicks(t.resp_rx, i.reply2);
  t.final_rx = AddTicks(t.resp_tx, i.round2);
  return t;
}

void Submit(storage::Store& store, storage::IngestBatch batch) {
  const absl::Status s =
      store.Submit(std::move(batch), [](absl::StatusOr<storage::IngestResult> r) {
        if (!r.ok())
          std::fprintf(stderr, "commit failed: %s\n", std::string(r.status().message()).c_str());
      });
  if (!s.ok()) {
    std::fprintf(stderr, "submit: %s\n", std::string(s.message()).c_str());
    std::exit(1);
  }
}

int Main(int argc, char** argv) {
  int devices = 100, samples = 1000;
  std::string dir = std::filesystem::temp_directory_path() / absl::StrCat("calib-e2e-", getpid());
  for (int k = 1; k + 1 < argc; k += 2) {
    const std::string flag = argv[k];
    if (flag == "--devices") devices = std::atoi(argv[k + 1]);
    if (flag == "--samples") samples = std::atoi(argv[k + 1]);
    if (flag == "--dir") dir = argv[k + 1];
  }
  std::filesystem::create_directories(dir);
  const calibration::Fleet fleet = calibration::MakeFleet(devices, 1);
  std::vector<std::string> ids;
  for (int k = 0; k < devices; ++k) ids.push_back(absl::StrCat("D", k));

  storage::StoreOptions options;
  options.path = dir + "/uwb.db";
  options.durability = storage::Durability::kNormal;
  auto store = storage::Store::Open(options);
  if (!store.ok()) {
    std::fprintf(stderr, "%s\n", std::string(store.status().message()).c_str());
    return 1;
  }
  // Ingest in batches of 1000 as gateways would; the generator keeps nothing.
  auto start = Clock::now();
  const std::string gateway = "gw-bench";
  storage::IngestBatch batch{gateway, {}};
  int64_t seq = 0, stored = 0;
  uint64_t clock = 0;
  calibration::Generate(fleet, samples, 7,
                        [&](int a, int b, const DsTwrIntervals& i, double /*reference*/) {
                          RangingSample s;
                          s.initiator = ids[a];
                          s.responder = ids[b];
                          clock += 1234567;
                          s.timestamps = Stamps(i, clock, clock * 3 + 99);
                          s.time_ns = 1'800'000'000'000'000'000 + seq * 1000;
                          s.gateway = gateway;
                          s.seq = ++seq;
                          batch.samples.push_back(std::move(s));
                          if (batch.samples.size() == 1000) {
                            Submit(**store, std::exchange(batch, {gateway, {}}));
                          }
                        });
  if (!batch.samples.empty()) Submit(**store, std::move(batch));
  (void)(*store)->Flush();
  stored = (*store)->stats().samples_inserted;
  std::printf("%d devices, %lld samples stored in %.1f s (%.0f samples/s); peak RSS %.0f MiB\n",
              devices, static_cast<long long>(stored), Seconds(start), stored / Seconds(start),
              PeakRssMiB());

  // Baseline: the bare chunked scan of the same rows, timestamps included.
  start = Clock::now();
  storage::SampleQuery all;
  all.include_timestamps = true;
  int64_t scanned = 0;
  (void)(*store)->samples().ForEachSample(all, [&](const storage::SampleChunk& chunk) {
    scanned += static_cast<int64_t>(chunk.samples.size());
    return absl::OkStatus();
  });
  const double scan_s = Seconds(start);
  std::printf("%-34s %6.2f s  (%.1f M samples/s)\n", "baseline: bare scan of all rows", scan_s,
              scanned / scan_s / 1e6);

  calibration::Reference reference;
  calibration::DevicePositions positions;
  for (int k = 0; k < devices; ++k) positions[ids[k]] = {fleet.x_m[k], fleet.y_m[k], 0};
  reference.SetSurveyed(positions);
  for (calibration::Method method : {calibration::Method::kBest, calibration::Method::kPaper}) {
    start = Clock::now();
    absl::StatusOr<calibration::CalibrationDataset> data =
        jobs::LoadDataset(**store, reference, {});
    const double read_s = Seconds(start);
    if (!data.ok()) {
      std::fprintf(stderr, "%s\n", std::string(data.status().message()).c_str());
      return 1;
    }
    calibration::CalibrationOptions calibration_options;
    calibration_options.threads = 1;  // the server's default per job
    start = Clock::now();
    absl::StatusOr<calibration::CalibrationResult> result =
        calibration::Calibrate(*data, method, calibration_options);
    const double solve_s = Seconds(start);
    if (!result.ok()) {
      std::fprintf(stderr, "%s\n", std::string(result.status().message()).c_str());
      return 1;
    }
    double sum = 0;
    for (const calibration::DeviceDelay& d : result->devices) {
      const double e = d.delay_ticks - fleet.OwnClockDelay(std::stoi(d.id.substr(1)));
      sum += e * e;
    }
    const auto [anon, file] = RssNowMiB();
    std::printf(
        "%-8s read %5.2f s (%.2fx the bare scan) + solve %5.2f s = %5.2f s; "
        "delay RMS %.3f ticks\n         dataset %.0f MiB (%.1f B/sample); RSS now: heap "
        "%.0f MiB + mapped database pages %.0f MiB; peak RSS so far %.0f MiB\n",
        calibration::MethodName(method).c_str(), read_s, read_s / scan_s, solve_s, read_s + solve_s,
        std::sqrt(sum / result->devices.size()), data->MemoryBytes() / 1048576.0,
        static_cast<double>(data->MemoryBytes()) / data->samples(), anon, file, PeakRssMiB());
    if (method == calibration::Method::kBest) {
      std::printf("  target: best end to end <= 5 s: %s\n",
                  read_s + solve_s <= 5 ? "met" : "MISSED");
    }
  }
  store->reset();
  std::filesystem::remove_all(dir);
  return 0;
}

}  // namespace
}  // namespace uwb

int main(int argc, char** argv) { return uwb::Main(argc, argv); }
