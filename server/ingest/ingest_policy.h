// What the server accepts from a gateway, decided without gRPC: the checks that end a stream
// (a batch without a valid gateway id, too many samples), and per sample the checks that reject
// only that sample (ids, seq, time, 40-bit stamps, plausible intervals, unknown devices, a
// gateway token used for another gateway's id). Valid samples next to invalid ones are kept.
// Immutable after construction; thread-safe (the registry look-ups take their own readers).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "server/core/ds_twr.h"
#include "server/core/ranging_sample.h"
#include "storage/fleet.h"
#include "storage/ingest.h"

namespace uwb::ingest {

// What happens to samples naming devices that are not in the fleet registry.
enum class UnknownDevicePolicy {
  kAccept,  // store them (nothing a gateway measured is lost); register the devices later
  kReject,  // reject them, field "initiator"/"responder", until an operator registers them
};

struct PolicyOptions {
  int max_samples_per_batch = 10000;
  UnknownDevicePolicy unknown_devices = UnknownDevicePolicy::kAccept;
  IntervalLimits limits;
  // A gateway time outside [min_time_ns, now + max_clock_ahead_ns] is a broken clock, not a
  // measurement: 2000-01-01T00:00:00Z, and a day ahead of the server.
  int64_t min_time_ns = 946'684'800'000'000'000;
  int64_t max_clock_ahead_ns = 86'400'000'000'000;
};

// Who sends: a gateway token named in the token file may only send as that gateway.
struct Sender {
  std::string name;           // for messages
  std::string bound_gateway;  // empty: may send as any gateway (operators, unnamed tokens)
};

struct Rejection {
  uint32_t index = 0;  // of the sample in its batch
  std::string field;
  std::string reason;  // valid UTF-8, control characters escaped
};

struct PreparedBatch {
  storage::IngestBatch valid;  // what goes to the store
  std::vector<Rejection> rejections;
};

class IngestPolicy {
 public:
  // `fleet` is consulted only when unknown devices are rejected; `now_ns` is the server clock
  // (Unix ns) that stamps samples without a gateway time.
  IngestPolicy(storage::FleetRegistry& fleet, PolicyOptions options,
               std::function<int64_t()> now_ns);

  // INVALID_ARGUMENT (the stream ends: every later batch would fail the same way) for a batch
  // without a valid gateway id or with more than max_samples_per_batch samples.
  absl::Status CheckBatch(const std::string& gateway_id, uint64_t batch_seq,
                          int sample_count) const;

  // Splits a batch of `gateway_id` (passed CheckBatch) into the samples to store and the
  // rejected ones. Samples without time_ns get the server's receive time, so the store and
  // live positioning see the same time.
  PreparedBatch Prepare(const std::string& gateway_id, std::vector<RangingSample> samples,
                        const Sender& sender) const;

  const PolicyOptions& options() const { return options_; }

 private:
  storage::FleetRegistry& fleet_;
  const PolicyOptions options_;
  const std::function<int64_t()> now_ns_;
};

}  // namespace uwb::ingest
