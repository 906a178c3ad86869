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

namespace uwb::calibration {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

// splitmix64: fast, deterministic; normals by Box-Muller.
class FastRng {
 public:
  explicit FastRng(uint64_t seed) : state_(seed) {}
  uint64_t Bits() {
    uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  double Uniform() { return static_cast<double>(Bits() >> 11) * 0x1.0p-53; }
  double Normal() {
    const double u1 = 1.0 - Uniform(), u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

 private:
  uint64_t state_;
};

struct Fleet {
  std::vector<double> delay_ticks;  // physical total delay, true-time ticks
  std::vector<double> ppm;
  std::vector<double> x_m, y_m;
  double OwnClockDelay(int k) const { return (1 + ppm[k] * 1e-6) * delay_ticks[k]; }
  double DistanceM(int a, int b) const { return std::hypot(x_m[a] - x_m[b], y_m[a] - y_m[b]); }
};

Fleet MakeFleet(int devices, uint64_t seed) {
  FastRng rng(seed);
  Fleet f;
  for (int k = 0; k < devices; ++k) {
    f.delay_ticks.push_back(32872 + 40 * rng.Normal());
    f.ppm.push_back(-20 + 40 * rng.Uniform());
    f.x_m.push_back(50 * rng.Uniform());
    f.y_m.push_back(50 * rng.Uniform());
  }
  return f;
}

// One exchange of pair (a, b) in the delay model, intervals on each device's own clock.
DsTwrIntervals Exchange(const Fleet& f, int a, int b, double tof_ticks, FastRng& rng) {
  const double ea = f.ppm[a] * 1e-6, eb = f.ppm[b] * 1e-6;
  const double excess = rng.Uniform() < 0.1 ? MetersToTicks(0.1 + 0.9 * rng.Uniform()) : 0.0;
  const double flight = tof_ticks + excess;
  const double pair_delay = f.delay_ticks[a] + f.delay_ticks[b];
  const int64_t reply1 =
      static_cast<int64_t>(SecondsToTicks((300 + 40 * rng.Uniform() - 20) * 1e-6));
  const int64_t reply2 =
      static_cast<int64_t>(SecondsToTicks((500 + 40 * rng.Uniform() - 20) * 1e-6));
  const double noise = 8.0 * std::sqrt(2.0);  // two RX stamps per round
  const double round1 =
      (1 + ea) * (reply1 / (1 + eb) + pair_delay + 2 * flight) + noise * rng.Normal();
  const double round2 =
      (1 + eb) * (reply2 / (1 + ea) + pair_delay + 2 * flight) + noise * rng.Normal();
  return {std::llround(round1), reply1, std::llround(round2), reply2};
}

// Calls sink(a, b, intervals, reference_m) for every sample of every pair.
template <typename Sink>
void Generate(const Fleet& f, int samples_per_pair, uint64_t seed, Sink&& sink) {
  FastRng rng(seed);
  const int devices = static_cast<int>(f.ppm.size());
  for (int a = 0; a < devices; ++a) {
    for (int b = a + 1; b < devices; ++b) {
      const double d = f.DistanceM(a, b);
      const double tof = MetersToTicks(d);
      for (int k = 0; k < samples_per_pair; ++k) sink(a, b, Exchange(f, a, b, tof, rng), d);
    }
  }
}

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
