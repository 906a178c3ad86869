// Calibration at fleet scale: 100 devices, all 4950 pairs, 1000 exchanges per pair (~5 M
// samples), synthetic but physical (per-device delays and +-20 ppm crystals, 300/500 us
// replies, 8-tick RX noise, 10 % NLOS of 0.1-1 m). Prints wall times of the feed and of the
// `best` and `paper` solves, peak RSS (getrusage) after each stage, dataset bytes per sample,
// and ratios against baselines measured in the same run: generating the samples without
// storing them (feed), and one ADS-TWR pass over the stored samples (the least a solve must
// read). Timing is printed, never asserted.
// Usage: calibration_bench [--devices N] [--samples N] [--threads N]
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "server/core/calibration/calibration.h"
#include "server/core/calibration/dataset.h"
#include "server/core/dw1000_time.h"
#include "tests/bench/bench_util.h"
#include "tests/calibration/synthetic_fleet.h"

namespace uwb::calibration {
namespace {

using bench::Clock;
using bench::PeakRssMiB;
double Seconds(Clock::time_point start) { return bench::SecondsSince(start); }

double DelayRms(const CalibrationResult& r, const Fleet& f, const CalibrationDataset& data) {
  double sum = 0;
  for (const DeviceDelay& d : r.devices) {
    const double e = d.delay_ticks - f.OwnClockDelay(data.FindDevice(d.id));
    sum += e * e;
  }
  return std::sqrt(sum / static_cast<double>(r.devices.size()));
}

int Main(int argc, char** argv) {
  int devices = 100, samples = 1000, threads = 0;
  for (int k = 1; k + 1 < argc; k += 2) {
    const std::string flag = argv[k];
    const int value = std::atoi(argv[k + 1]);
    if (flag == "--devices")
      devices = value;
    else if (flag == "--samples")
      samples = value;
    else if (flag == "--threads")
      threads = value;
    else {
      std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  const Fleet fleet = MakeFleet(devices, 1);
  const int64_t pairs = static_cast<int64_t>(devices) * (devices - 1) / 2;
  std::printf("%d devices, %lld pairs, %d samples per pair (%lld samples)\n", devices,
              static_cast<long long>(pairs), samples, static_cast<long long>(pairs * samples));
  std::printf("peak RSS at start: %.1f MiB\n", PeakRssMiB());

  // Baseline 1: generation alone.
  auto t0 = Clock::now();
  double checksum = 0;
  Generate(fleet, samples, 2, [&](int, int, const DsTwrIntervals& i, double) {
    checksum += static_cast<double>(i.round1 - i.reply1);
  });
  const double generate_s = Seconds(t0);

  // The feed: the same generation, every sample added to the dataset by device index.
  t0 = Clock::now();
  CalibrationDataset data;
  for (int k = 0; k < devices; ++k) data.DeviceIndex(absl::StrCat("D", k));
  Generate(fleet, samples, 2,
           [&](int a, int b, const DsTwrIntervals& i, double d) { data.Add(a, b, i, d); });
  data.Shrink();
  const double feed_s = Seconds(t0);
  std::printf(
      "feed:  %7.3f s  (generation alone %.3f s; add %.1f ns/sample) %lld samples, %lld "
      "invalid, %.2f bytes/sample; peak RSS %.1f MiB\n",
      feed_s, generate_s, 1e9 * (feed_s - generate_s) / static_cast<double>(data.samples()),
      static_cast<long long>(data.samples()), static_cast<long long>(data.invalid_samples()),
      static_cast<double>(data.MemoryBytes()) / static_cast<double>(data.samples()), PeakRssMiB());

  // Baseline 2: one ADS-TWR pass over the stored samples.
  t0 = Clock::now();
  double sum = 0;
  for (const PairData& p : data.pairs()) {
    for (const PairSample& s : p.samples) sum += AdsTofTicks(s.Intervals());
  }
  const double pass_s = Seconds(t0);
  std::printf("one ADS pass over the dataset: %.3f s\n", pass_s);

  CalibrationOptions options;
  options.threads = threads;
  for (Method m : {Method::kBest, Method::kPaper}) {
    t0 = Clock::now();
    absl::StatusOr<CalibrationResult> r = Calibrate(data, m, options);
    const double solve_s = Seconds(t0);
    if (!r.ok()) {
      std::fprintf(stderr, "%s: %s\n", MethodName(m).c_str(), r.status().ToString().c_str());
      return 1;
    }
    std::printf(
        "%-5s solve %7.3f s = %6.1fx one ADS pass; feed + solve %.3f s; %d iterations; "
        "delay RMS vs truth %.3f ticks; peak RSS %.1f MiB\n",
        MethodName(m).c_str(), solve_s, solve_s / pass_s, feed_s + solve_s, r->iterations,
        DelayRms(*r, fleet, data), PeakRssMiB());
  }
  std::printf("(checksums %.0f %.0f)\n", checksum, sum);
  return 0;
}

}  // namespace
}  // namespace uwb::calibration

int main(int argc, char** argv) { return uwb::calibration::Main(argc, argv); }
