// The Ingest gRPC service: each gateway stream's batches are validated sample by sample, handed
// to the store's writer, and acknowledged in order once committed. At most `max_in_flight`
// batches per stream await their commit; beyond that the handler stops reading, so HTTP/2 flow
// control slows the gateway and server memory stays bounded. Thread-safe.
#pragma once

#include <cstdint>

#include "server/core/ds_twr.h"
#include "server/live/position_tracker.h"
#include "server/rpc/auth.h"
#include "storage/store.h"
#include "uwb/v1/ingest.grpc.pb.h"

namespace uwb::rpc {

// What happens to samples naming devices that are not in the fleet registry.
enum class UnknownDevicePolicy {
  kAccept,  // store them (nothing a gateway measured is lost); register the devices later
  kReject,  // reject them, field "initiator"/"responder", until an operator registers them
};

struct IngestOptions {
  int max_samples_per_batch = 10000;
  int max_in_flight = 8;  // batches per stream awaiting commit
  UnknownDevicePolicy unknown_devices = UnknownDevicePolicy::kAccept;
  IntervalLimits limits;
};

class IngestService final : public v1::Ingest::Service {
 public:
  // `tracker` (may be null) gets every committed batch that held no duplicates.
  IngestService(storage::Store& store, const Authorizer& auth, IngestOptions options,
                live::PositionTracker* tracker = nullptr)
      : store_(store), auth_(auth), options_(options), tracker_(tracker) {}

  grpc::Status StreamSamples(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::BatchAck, v1::SampleBatch>* stream) override;

 private:
  storage::Store& store_;
  const Authorizer& auth_;
  const IngestOptions options_;
  live::PositionTracker* tracker_;
};

}  // namespace uwb::rpc
