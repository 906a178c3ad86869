// DW1000 time base: the 40-bit system counter, its tick, and interval arithmetic modulo 2^40.
// Pure constants and constexpr functions; thread-safe.
#pragma once

#include <cstdint>

namespace uwb {

// One tick of the DW1000 system time counter: 1 / (128 * 499.2 MHz), about 15.65 ps.
inline constexpr double kTickSeconds = 1.0 / (128.0 * 499.2e6);
inline constexpr double kTicksPerSecond = 128.0 * 499.2e6;

// The counter is 40 bits wide and wraps about every 17.2 s.
inline constexpr int kTimestampBits = 40;
inline constexpr uint64_t kTimestampModulus = uint64_t{1} << kTimestampBits;
inline constexpr uint64_t kTimestampMask = kTimestampModulus - 1;

// Speed of light in vacuum and the default in air (refractive index 1.00027, the paper's value).
inline constexpr double kSpeedOfLightVacuumMps = 299792458.0;
inline constexpr double kAirRefractiveIndex = 1.00027;
inline constexpr double kSpeedOfLightAirMps = kSpeedOfLightVacuumMps / kAirRefractiveIndex;

constexpr bool IsTimestamp(uint64_t value) { return value <= kTimestampMask; }

// Ticks elapsed from `start` to `end` on one device's counter, across at most one wrap.
// The result is in [0, 2^40); an `end` that is really before `start` shows up as ~17 s.
constexpr int64_t IntervalTicks(uint64_t start, uint64_t end) {
  return static_cast<int64_t>((end - start) & kTimestampMask);
}

// Adds a (possibly negative) tick offset to a timestamp, modulo 2^40.
constexpr uint64_t AddTicks(uint64_t timestamp, int64_t ticks) {
  return (timestamp + static_cast<uint64_t>(ticks)) & kTimestampMask;
}

constexpr double TicksToSeconds(double ticks) { return ticks * kTickSeconds; }
constexpr double SecondsToTicks(double seconds) { return seconds * kTicksPerSecond; }

// Light travel over `ticks` of time, at `speed_mps` (default: in air).
constexpr double TicksToMeters(double ticks, double speed_mps = kSpeedOfLightAirMps) {
  return ticks * kTickSeconds * speed_mps;
}
constexpr double MetersToTicks(double meters, double speed_mps = kSpeedOfLightAirMps) {
  return meters / speed_mps * kTicksPerSecond;
}

}  // namespace uwb
