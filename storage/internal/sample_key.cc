#include "storage/internal/sample_key.h"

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

int64_t DerivedSeq(int32_t initiator_key, uint64_t poll_tx) {
  constexpr uint64_t kKeyBits = 22;
  const uint64_t key = static_cast<uint64_t>(initiator_key) & ((uint64_t{1} << kKeyBits) - 1);
  return static_cast<int64_t>(kDerivedSeqBit | (key << kTimestampBits) |
                              (poll_tx & kTimestampMask));
}

}  // namespace uwb::storage::internal
