// A synthetic but physical fleet for calibration benchmarks: per-device delays (sigma 40
// ticks) and +-20 ppm crystals on a 50 x 50 m floor, 300/500 us replies, 8-tick RX noise,
// 10 % NLOS of 0.1-1 m, generated fast enough to feed millions of samples. Header-only, shared
// by calibration_bench (in memory) and calibration_e2e_bench (through SQLite). Not thread-safe.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "server/core/ds_twr.h"
#include "server/core/dw1000_time.h"

namespace uwb::calibration {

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

inline Fleet MakeFleet(int devices, uint64_t seed) {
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
inline DsTwrIntervals Exchange(const Fleet& f, int a, int b, double tof_ticks, FastRng& rng) {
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

}  // namespace uwb::calibration
