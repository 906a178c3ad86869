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

namespace uwb::live::testing {

struct TagRadio {
  uint64_t origin_ticks = 0x0123456789ull;  // the tag's counter at t = 0
  double ppm = 0;                           // its crystal offset
  bool initiates = true;                    // false: the anchor polls, the tag responds
};

// The counter of a clock with `origin` and `ppm` at true time t_s, modulo 2^40.
inline uint64_t Counter(uint64_t origin, double ppm, double t_s) {
  const long double ticks = static_cast<long double>(t_s) * kTicksPerSecond * (1 + ppm * 1e-6L);
  return (origin + static_cast<uint64_t>(std::llround(ticks))) & kTimestampMask;
}

// One exchange of `tag` with `anchor` starting at true time t_s, at `distance_m`, as measured
// with both devices' delays at the default (65744 ticks together, what the tracker assumes for
// uncalibrated devices). `time_ns` is the sample's wall time (0: none).
inline RangingSample Exchange(const std::string& tag, const std::string& anchor, double t_s,
                              double distance_m, const TagRadio& radio = {}, int64_t time_ns = 0) {
  const int64_t flight = static_cast<int64_t>(MetersToTicks(distance_m));
  const int64_t delay = 65744;
  const int64_t reply1 = static_cast<int64_t>(SecondsToTicks(300e-6));
  const int64_t reply2 = static_cast<int64_t>(SecondsToTicks(500e-6));
  const uint64_t tag_clock = Counter(radio.origin_ticks, radio.ppm, t_s);
  const uint64_t anchor_clock = Counter(std::hash<std::string>{}(anchor) & kTimestampMask, 0, t_s);
  const uint64_t a0 = radio.initiates ? tag_clock : anchor_clock;
  const uint64_t b0 = radio.initiates ? anchor_clock : tag_clock;
  RangingSample s;
  s.initiator = radio.initiates ? tag : anchor;
  s.responder = radio.initiates ? anchor : tag;
  s.timestamps.poll_tx = a0;
  s.timestamps.poll_rx = b0;
  s.timestamps.resp_tx = AddTicks(b0, reply1);
  s.timestamps.resp_rx = AddTicks(a0, reply1 + 2 * flight + delay);
  s.timestamps.final_tx = AddTicks(s.timestamps.resp_rx, reply2);
  s.timestamps.final_rx = AddTicks(s.timestamps.resp_tx, reply2 + 2 * flight + delay);
  if (time_ns != 0) s.time_ns = time_ns;
  return s;
}

}  // namespace uwb::live::testing
