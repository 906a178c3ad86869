// Small helpers shared by the benchmark programs: elapsed wall time and the process's peak
// resident memory. Header-only; thread-safe.
#pragma once

#include <sys/resource.h>

#include <chrono>

namespace uwb::bench {

using Clock = std::chrono::steady_clock;

inline double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }
inline double SecondsSince(Clock::time_point start) { return Seconds(Clock::now() - start); }

// Peak resident set size of this process so far, MiB (ru_maxrss is in KiB on Linux).
inline double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;
}

}  // namespace uwb::bench
