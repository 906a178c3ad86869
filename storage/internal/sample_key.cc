#include "storage/internal/sample_key.h"

#include <cmath>

namespace uwb::storage::internal {
namespace {

class Fnv1a {
 public:
  void Add(uint64_t v) {
    for (int k = 0; k < 8; ++k) hash_ = (hash_ ^ ((v >> (8 * k)) & 0xff)) * 0x100000001b3ULL;
  }
  uint64_t value() const { return hash_; }

 private:
  uint64_t hash_ = 0xcbf29ce484222325ULL;
};

}  // namespace

int64_t ContentHash(int32_t initiator_key, int32_t responder_key, const DsTwrTimestamps& t) {
  Fnv1a h;
  h.Add(static_cast<uint64_t>(initiator_key));
  h.Add(static_cast<uint64_t>(responder_key));
  for (uint64_t v : {t.poll_tx, t.poll_rx, t.resp_tx, t.resp_rx, t.final_tx, t.final_rx}) h.Add(v);
  return static_cast<int64_t>(h.value() >> 1);
}

namespace {

constexpr int kLapBits = 22;  // 2^22 laps of 17.2 s: the key range is reused after 2.3 years
constexpr uint64_t kLapMask = (uint64_t{1} << kLapBits) - 1;

// The clock's turn at time_ns, taking poll_tx's place within the turn into account:
// (t - poll_tx) / 2^40 in ticks, split into the whole lap and the ticks into it. Long double:
// t in ticks exceeds 2^64.
struct Lap {
  int64_t number;
  long double ticks_in;
};

Lap LapOf(int64_t time_ns, uint64_t poll_tx) {
  constexpr long double kTicksPerNs = 128.0L * 499.2e6L / 1e9L;
  const long double modulus = static_cast<long double>(kTimestampModulus);
  const long double ticks = static_cast<long double>(time_ns) * kTicksPerNs -
                            static_cast<long double>(poll_tx & kTimestampMask);
  const long double number = std::floor(ticks / modulus);
  return {static_cast<int64_t>(number), ticks - number * modulus};
}

int64_t SeqOfLap(int64_t lap, uint64_t poll_tx) {
  return static_cast<int64_t>(kDerivedSeqBit |
                              ((static_cast<uint64_t>(lap) & kLapMask) << kTimestampBits) |
                              (poll_tx & kTimestampMask));
}

}  // namespace

int64_t DerivedSeq(int64_t time_ns, uint64_t poll_tx) {
  return SeqOfLap(LapOf(time_ns, poll_tx).number, poll_tx);
}

std::optional<int64_t> PreviousLapSeq(int64_t time_ns, uint64_t poll_tx, int64_t window_ns) {
  const Lap lap = LapOf(time_ns, poll_tx);
  constexpr long double kTicksPerNs = 128.0L * 499.2e6L / 1e9L;
  if (lap.ticks_in >= static_cast<long double>(window_ns) * kTicksPerNs) return std::nullopt;
  return SeqOfLap(lap.number - 1, poll_tx);
}

}  // namespace uwb::storage::internal
