// Test support for zones end to end: a 20 x 10 m room with six surveyed anchors at one height
// (2D fixes), and the DS-TWR exchanges a tag at a given point would produce with DecaWave's
// default antenna delays (which the tracker applies to registered devices without a
// calibration), so the real tracker solves fixes within millimetres of the intended path.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "server/core/antenna_delay.h"
#include "server/core/dw1000_time.h"
#include "server/core/ranging_sample.h"
#include "storage/store.h"

namespace uwb::zones::test {

struct SiteAnchor {
  std::string id;
  double x_m, y_m;
};

inline std::vector<SiteAnchor> RoomAnchors() {
  return {{"A0", 0, 0},   {"A1", 10, 0},  {"A2", 20, 0},
          {"A3", 20, 10}, {"A4", 10, 10}, {"A5", 0, 10}};
}

// Registers the anchors (surveyed) and `tags` (with the default programmed delay).
inline absl::Status RegisterRoom(storage::Store& store, const std::vector<std::string>& tags) {
  for (const SiteAnchor& a : RoomAnchors()) {
    Device d;
    d.id = a.id;
    d.role = DeviceRole::kAnchor;
    d.position = Position3{a.x_m, a.y_m, 0};
    d.antenna_delay_ticks = kDefaultTotalDelayTicks;
    if (auto s = store.fleet().UpsertDevice(d); !s.ok()) return s.status();
  }
  for (const std::string& t : tags) {
    Device d;
    d.id = t;
    d.role = DeviceRole::kTag;
    d.antenna_delay_ticks = kDefaultTotalDelayTicks;
    if (auto s = store.fleet().UpsertDevice(d); !s.ok()) return s.status();
  }
  return absl::OkStatus();
}

// One exchange tag -> anchor over `distance_m`, 300/500 us replies; `n` varies the replies and
// the anchor's clock.
inline RangingSample Exchange(const std::string& tag, const std::string& anchor, double distance_m,
                              int64_t time_ns, uint64_t n) {
  const int64_t flight = std::llround(MetersToTicks(distance_m));
  const int64_t delay = std::llround(2 * kDefaultTotalDelayTicks);  // T_dAB of two default devices
  const int64_t reply1 = std::llround(SecondsToTicks(300e-6)) + static_cast<int64_t>(n % 97);
  const int64_t reply2 = std::llround(SecondsToTicks(500e-6)) + static_cast<int64_t>(n % 89);
  // The tag's clock follows time_ns (the tracker groups a tag's rounds by its own clock); the
  // anchor's is arbitrary per exchange. 63.8976 GHz = 638976 / 10000 ticks per ns; the product
  // wraps modulo 2^64, a multiple of the 2^40 the stamp keeps.
  const uint64_t ns = static_cast<uint64_t>(time_ns);
  const uint64_t a0 = (ns / 10000 * 638976 + ns % 10000 * 638976 / 10000) & kTimestampMask;
  const uint64_t b0 = (0xABCDEF012ull + n * 104729ull * 999983ull) & kTimestampMask;
  RangingSample s;
  s.initiator = tag;
  s.responder = anchor;
  s.timestamps.poll_tx = a0;
  s.timestamps.poll_rx = b0;
  s.timestamps.resp_tx = AddTicks(b0, reply1);
  s.timestamps.resp_rx = AddTicks(a0, reply1 + 2 * flight + delay);
  s.timestamps.final_tx = AddTicks(s.timestamps.resp_rx, reply2);
  s.timestamps.final_rx = AddTicks(s.timestamps.resp_tx, reply2 + 2 * flight + delay);
  s.time_ns = time_ns;
  return s;
}

// A walk of `tag` from (x0, y) to (x1, y) at 1 m/s: one epoch (an exchange with every anchor,
// 1 ms apart) every 100 ms from start_ns; x0 == x1 is one epoch there. `*n` numbers the
// exchanges (distinct clocks).
inline std::vector<RangingSample> Walk(const std::string& tag, double x0, double x1, double y,
                                       int64_t start_ns, uint64_t* n) {
  std::vector<RangingSample> samples;
  const int steps = static_cast<int>(std::lround(std::abs(x1 - x0) * 10));
  for (int k = 0; k <= steps; ++k) {
    const double x = steps == 0 ? x0 : x0 + (x1 - x0) * k / steps;  // 0 / 0 would be NaN
    const int64_t t = start_ns + int64_t{k} * 100'000'000;
    int a = 0;
    for (const SiteAnchor& anchor : RoomAnchors()) {
      const double d = std::hypot(x - anchor.x_m, y - anchor.y_m);
      samples.push_back(Exchange(tag, anchor.id, d, t + int64_t{a++} * 1'000'000, ++*n));
    }
  }
  return samples;
}

}  // namespace uwb::zones::test
