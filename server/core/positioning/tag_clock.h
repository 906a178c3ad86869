// A tag's own DW1000 clock as the time base of its ranging epochs. Gateways' receive times (or
// the server's, for a log replayed without time_ns) say little about when a tag ranged: a
// whole replayed log arrives within milliseconds. The tag's 40-bit stamps do: they are
// unwrapped across the 17.2 s wrap (to the nearest lap of the newest stamp, or by the wall
// clock across gaps longer than a few seconds), scaled by the tag's drift against the anchors,
// and mapped to Unix time from the first sample's wall time. Pure; not thread-safe (one tag,
// one owner).
#pragma once

#include <cstdint>
#include <optional>

#include "server/core/ranging_sample.h"

namespace uwb::positioning {

struct TagClockOptions {
  // A stamp this far before the newest (tag clock, ns) is not a late arrival but a clock that
  // jumped (the tag restarted): the clock starts afresh.
  int64_t reset_after_ns = 1'000'000'000;
  // Wall-clock gaps longer than this choose the lap of the next stamp (nearest-lap unwrapping
  // is only unambiguous within half a wrap, 8.6 s).
  int64_t wall_hint_after_ns = 4'000'000'000;
  // The Unix mapping follows the wall clock at most this fast (fraction of elapsed time), so it
  // absorbs drift and gateway jitter yet stays monotonic and keeps a replay's spacing.
  double max_slew = 1e-4;
  // A mapping more than this behind the wall clock jumps to it (missed laps, a drift estimate
  // gone wrong): fixes never lag the samples' time by more.
  int64_t max_behind_ns = 1'000'000'000;
};

// Which of a sample's stamps are the tag's, and its rate against the other device.
struct TagStamp {
  uint64_t ticks = 0;   // poll_tx when the tag initiated, poll_rx when it responded
  double rate_ppm = 0;  // tag clock rate minus the anchor's, ppm (from the exchange's spans)
};
TagStamp TagStampOf(const RangingSample& sample, bool tag_is_initiator);

class TagClock {
 public:
  struct Reading {
    int64_t ticks = 0;    // unwrapped tag clock, ticks
    int64_t unix_ns = 0;  // the tag's clock mapped to Unix time
    bool reset = false;   // the clock started afresh at this stamp
  };

  explicit TagClock(TagClockOptions options = {}) : options_(options) {}

  // One of the tag's stamps with the sample's wall time (gateway or server receive time).
  Reading Read(const TagStamp& stamp, int64_t wall_ns);

  double drift_ppm() const { return drift_ppm_; }  // estimated tag rate against the anchors
  int64_t newest_ticks() const { return newest_ticks_; }

 private:
  void Start(uint64_t raw, int64_t wall_ns);
  double NsPerTick() const;

  TagClockOptions options_;
  bool started_ = false;
  uint64_t newest_raw_ = 0;
  int64_t newest_ticks_ = 0;
  int64_t newest_wall_ns_ = 0;
  int64_t origin_ticks_ = 0;   // the mapping: origin_ns at origin_ticks, then NsPerTick()
  long double origin_ns_ = 0;  // Unix ns need 64 bits of mantissa (a double's ulp is 256 ns)
  double drift_ppm_ = 0;
  int drift_samples_ = 0;
};

}  // namespace uwb::positioning
