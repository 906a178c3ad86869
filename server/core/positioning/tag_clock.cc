#include "server/core/positioning/tag_clock.h"

#include <algorithm>
#include <cmath>

#include "server/core/dw1000_time.h"

namespace uwb::positioning {
namespace {

constexpr int64_t kHalfWrap = static_cast<int64_t>(kTimestampModulus / 2);
constexpr double kMaxPlausiblePpm = 200;  // crystals are +-20 ppm; beyond: a corrupt exchange

// `raw - base` on the 40-bit counter, as the nearest signed step in [-2^39, 2^39).
int64_t NearestStep(uint64_t base, uint64_t raw) {
  const int64_t step = IntervalTicks(base, raw);
  return step >= kHalfWrap ? step - static_cast<int64_t>(kTimestampModulus) : step;
}

}  // namespace

TagStamp TagStampOf(const RangingSample& s, bool tag_is_initiator) {
  const DsTwrTimestamps& t = s.timestamps;
  // Both devices time the same stretch, from the poll to the final: their ratio is the clocks'.
  const double initiator_span = static_cast<double>(IntervalTicks(t.poll_tx, t.final_tx));
  const double responder_span = static_cast<double>(IntervalTicks(t.poll_rx, t.final_rx));
  TagStamp stamp;
  stamp.ticks = tag_is_initiator ? t.poll_tx : t.poll_rx;
  const double tag = tag_is_initiator ? initiator_span : responder_span;
  const double other = tag_is_initiator ? responder_span : initiator_span;
  stamp.rate_ppm = other > 0 ? (tag / other - 1) * 1e6 : 0;
  return stamp;
}

double TagClock::NsPerTick() const { return 1e9 / kTicksPerSecond / (1 + drift_ppm_ * 1e-6); }

void TagClock::Start(uint64_t raw, int64_t wall_ns) {
  started_ = true;
  newest_raw_ = raw;
  newest_ticks_ = static_cast<int64_t>(raw);
  newest_wall_ns_ = wall_ns;
  origin_ticks_ = newest_ticks_;
  origin_ns_ = static_cast<long double>(wall_ns);
}

TagClock::Reading TagClock::Read(const TagStamp& stamp, int64_t wall_ns) {
  if (std::isfinite(stamp.rate_ppm) && std::abs(stamp.rate_ppm) < kMaxPlausiblePpm) {
    // A running mean that becomes an exponential one: the first exchanges count fully.
    drift_samples_ = std::min(drift_samples_ + 1, 64);
    drift_ppm_ += (stamp.rate_ppm - drift_ppm_) / drift_samples_;
  }
  const uint64_t raw = stamp.ticks & kTimestampMask;
  if (!started_) {
    Start(raw, wall_ns);
    return {newest_ticks_, wall_ns, false};
  }
  int64_t step = NearestStep(newest_raw_, raw);
  const int64_t wall_gap_ns = wall_ns - newest_wall_ns_;
  if (wall_gap_ns > options_.wall_hint_after_ns) {
    // Laps the nearest step cannot see: as many as the wall clock says passed.
    const double expected_ticks = static_cast<double>(wall_gap_ns) / NsPerTick();
    const double laps = std::round((expected_ticks - static_cast<double>(step)) /
                                   static_cast<double>(kTimestampModulus));
    step += static_cast<int64_t>(laps) * static_cast<int64_t>(kTimestampModulus);
  }
  const int64_t ticks = newest_ticks_ + step;
  if (static_cast<double>(-step) * NsPerTick() > static_cast<double>(options_.reset_after_ns)) {
    Start(raw, wall_ns);
    return {newest_ticks_, wall_ns, true};
  }
  if (step > 0) {
    // Advance the mapping to the new newest stamp, then let it follow the wall clock.
    const long double elapsed_ns = static_cast<long double>(ticks - origin_ticks_) * NsPerTick();
    origin_ns_ += elapsed_ns;
    origin_ticks_ = ticks;
    const long double lead_ns = origin_ns_ - static_cast<long double>(wall_ns);
    if (lead_ns < -static_cast<long double>(options_.max_behind_ns)) {
      origin_ns_ = static_cast<long double>(wall_ns);
    } else {
      const long double slew = options_.max_slew * elapsed_ns;
      origin_ns_ += std::clamp(-lead_ns, -slew, slew);
    }
    newest_raw_ = raw;
    newest_ticks_ = ticks;
    newest_wall_ns_ = std::max(newest_wall_ns_, wall_ns);
  }
  const long double unix_ns =
      origin_ns_ + static_cast<long double>(ticks - origin_ticks_) * NsPerTick();
  return {ticks, static_cast<int64_t>(std::llround(unix_ns)), false};
}

}  // namespace uwb::positioning
