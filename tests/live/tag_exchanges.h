// Test support: DS-TWR exchanges as a real tag makes them — its stamps read from one
// free-running 40-bit clock (an origin and a crystal offset), each anchor's from its own — at a
// known distance, so the tracker's tag-clock epochs see what they would on a site.
// Header-only; pure.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <string>

#include "server/core/dw1000_time.h"
#include "server/core/ranging_sample.h"

namespace uwb::live::test {

struct TagRadio {
  uint64_t origin_ticks = 0x0123456789ull;  // the tag's counter at t = 0
  double ppm = 0;                           // its crystal offset
  bool initiates = true;                    // false: the anchor polls, the tag responds
};

// The counter of a clock with `origin` and `ppm` at true time t_s, modulo 2^40.
inline uint64_t Counter(uint64_t origin, double ppm, long double t_s) {
  const long double ticks = t_s * kTicksPerSecond * (1 + ppm * 1e-6L);
  return (origin + static_cast<uint64_t>(std::llround(ticks))) & kTimestampMask;
}

// One exchange of `tag` with `anchor` starting at true time t_s, at `distance_m`, played in true
// time (replies programmed on each device's own clock) with both devices' delays at the default
// (65744 ticks together, what the tracker assumes for uncalibrated devices). `time_ns` is the
// sample's wall time (0: none). Anchors' clocks run true.
inline RangingSample Exchange(const std::string& tag, const std::string& anchor, double t_s,
                              double distance_m, const TagRadio& radio = {}, int64_t time_ns = 0) {
  const long double flight_s = distance_m / kSpeedOfLightAirMps + 65744 / 2.0L / kTicksPerSecond;
  const uint64_t anchor_origin = std::hash<std::string>{}(anchor)&kTimestampMask;
  const double a_ppm = radio.initiates ? radio.ppm : 0, b_ppm = radio.initiates ? 0 : radio.ppm;
  const uint64_t a_origin = radio.initiates ? radio.origin_ticks : anchor_origin;
  const uint64_t b_origin = radio.initiates ? anchor_origin : radio.origin_ticks;
  const long double t0 = t_s;                                 // poll sent
  const long double t1 = t0 + flight_s;                       // poll received
  const long double t2 = t1 + 300e-6L / (1 + b_ppm * 1e-6L);  // response sent
  const long double t3 = t2 + flight_s;
  const long double t4 = t3 + 500e-6L / (1 + a_ppm * 1e-6L);  // final sent
  const long double t5 = t4 + flight_s;
  RangingSample s;
  s.initiator = radio.initiates ? tag : anchor;
  s.responder = radio.initiates ? anchor : tag;
  s.timestamps.poll_tx = Counter(a_origin, a_ppm, t0);
  s.timestamps.poll_rx = Counter(b_origin, b_ppm, t1);
  s.timestamps.resp_tx = Counter(b_origin, b_ppm, t2);
  s.timestamps.resp_rx = Counter(a_origin, a_ppm, t3);
  s.timestamps.final_tx = Counter(a_origin, a_ppm, t4);
  s.timestamps.final_rx = Counter(b_origin, b_ppm, t5);
  if (time_ns != 0) s.time_ns = time_ns;
  return s;
}

}  // namespace uwb::live::test
