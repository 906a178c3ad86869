// One ranging sample as gateways report it and the sample log stores it: who ranged with whom,
// the six raw timestamps, and where and when it was collected. A plain value type.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "server/core/ds_twr.h"

namespace uwb {

// Gateways number their samples up to kMaxGatewaySeq (on the wire 0 means none). Seqs with bit 62
// set are the store's own, derived for samples that came without one, so the two can never meet.
inline constexpr uint64_t kDerivedSeqBit = uint64_t{1} << 62;
inline constexpr uint64_t kMaxGatewaySeq = kDerivedSeqBit - 1;

struct RangingSample {
  std::string initiator;  // device id of A (stamps poll_tx, resp_rx, final_tx)
  std::string responder;  // device id of B
  DsTwrTimestamps timestamps;
  std::optional<int64_t> time_ns;  // gateway receive time, Unix nanoseconds
  std::string gateway;             // empty when unknown
  std::optional<uint64_t> seq;     // gateway's sequence number, <= kMaxGatewaySeq
  std::optional<double> rx_power_dbm;
  friend bool operator==(const RangingSample&, const RangingSample&) = default;
};

}  // namespace uwb
