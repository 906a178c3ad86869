// Reading stored ranging samples: the calibration scan (samples of a set of devices or pairs in
// a time window, delivered in fixed-size chunks so memory stays bounded however many match) and
// counts. Each call takes its own reader connection and one read snapshot (WAL: never blocked
// by the writer, never "database is locked"). Thread-safe; callbacks run on the caller's thread.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "server/core/ds_twr.h"
#include "server/core/ranging_sample.h"

namespace uwb::storage {

namespace internal {
struct StoreContext;
}

// Devices and gateways are interned: rows carry small integer keys. A key names the same id for
// the life of the file; DeviceKeyTable()[key] is its id ("" for unused keys).
using DeviceKey = int32_t;
using GatewayKey = int32_t;

struct StoredSample {
  int64_t row_id = 0;  // insertion order
  DeviceKey initiator = 0;
  DeviceKey responder = 0;
  GatewayKey gateway = 0;
  int64_t seq = -1;  // -1 when the gateway sent none
  int64_t time_ns = 0;
  // Raw ADS-TWR time of flight, AdsTofTicks(intervals): includes half the pair's total delay.
  double ads_tof_ticks = 0;
  // Only filled when SampleQuery::include_timestamps (calibration needs just the ToF).
  DsTwrTimestamps timestamps;
  double rx_power_dbm = std::numeric_limits<double>::quiet_NaN();  // NaN when not reported
};

struct SampleQuery {
  // A sample matches when both of its devices are in `devices` (empty: any device) ...
  std::vector<std::string> devices;
  // ... and its unordered pair is in `pairs` (empty: any pair; (A,B) also matches B->A).
  std::vector<std::pair<std::string, std::string>> pairs;
  // ... and from_ns <= time_ns < to_ns.
  int64_t from_ns = std::numeric_limits<int64_t>::min();
  int64_t to_ns = std::numeric_limits<int64_t>::max();
  bool include_timestamps = false;
  int64_t chunk_size = 8192;  // samples per callback (the last chunk may be shorter)
};

struct SampleChunk {
  absl::Span<const StoredSample> samples;
  const std::vector<std::string>* device_ids;   // index = DeviceKey
  const std::vector<std::string>* gateway_ids;  // index = GatewayKey
};

// Return a non-OK status to stop the scan; ForEachSample then returns it.
using SampleChunkCallback = std::function<absl::Status(const SampleChunk& chunk)>;

class SampleReader {
 public:
  explicit SampleReader(internal::StoreContext* context) : context_(context) {}

  // Streams every matching sample exactly once, in time order when a window is given (else in
  // insertion order). Unknown device ids simply match nothing. Returns the number delivered.
  absl::StatusOr<int64_t> ForEachSample(const SampleQuery& query,
                                        const SampleChunkCallback& callback);

  // Convenience for small results (tests, exports): the matching samples as submitted
  // (time_ns as stored, gateway and seq filled in).
  absl::StatusOr<std::vector<RangingSample>> ReadSamples(SampleQuery query);

  absl::StatusOr<int64_t> CountSamples();  // exact; a full index scan
  absl::StatusOr<std::vector<std::string>> DeviceKeyTable();
  absl::StatusOr<std::vector<std::string>> GatewayKeyTable();

 private:
  internal::StoreContext* context_;
};

// The sample as the gateway sent it, ids resolved through the chunk's tables.
RangingSample ToRangingSample(const StoredSample& sample, const SampleChunk& chunk);

}  // namespace uwb::storage
