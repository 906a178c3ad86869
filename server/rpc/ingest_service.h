// The Ingest gRPC service. Each gateway stream is an event-driven reactor (no thread per
// stream): batches are read as raw bytes and parsed here, so a malformed message is told apart
// from the end of the stream (INVALID_ARGUMENT with a reason); the ingest policy splits each
// batch into samples to store and rejections; the store commits; acks go out in order once
// committed. At most `max_in_flight_samples` samples of a stream await their commit (plus the
// batch that crossed the limit), and a full store queue pauses reading — HTTP/2 flow control then
// slows the gateway. A failed commit ends the stream at once with UNAVAILABLE and the database's
// reason, and a stream silent for `idle_timeout` is closed. Thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "grpcpp/support/byte_buffer.h"
#include "grpcpp/support/server_callback.h"
#include "server/edge/auth.h"
#include "server/edge/ingest_counters.h"
#include "server/edge/stream_limits.h"
#include "server/ingest/ingest_policy.h"
#include "server/live/position_tracker.h"
#include "storage/store.h"
#include "uwb/v1/ingest.grpc.pb.h"

namespace uwb::rpc {

struct IngestOptions {
  ingest::PolicyOptions policy;
  // Samples per stream read and not yet acknowledged before reading pauses; counted in samples
  // (a batch counts at least 1) so the window does not depend on the gateway's batch size. Large
  // enough that a single gateway keeps the writer's group commit big (~64 batches of 500): the
  // samples themselves wait in the store's bounded queue, this only bounds a stream's share.
  int64_t max_in_flight_samples = 32 * 1024;
  // A stream that delivers no batch for this long is closed with UNAVAILABLE (the gateway
  // reconnects when it has data); 0 never closes.
  std::chrono::milliseconds idle_timeout{std::chrono::minutes(10)};
};

class IngestStream;

class IngestService final
    : public v1::Ingest::WithRawCallbackMethod_StreamSamples<v1::Ingest::Service> {
 public:
  // `tracker` (may be null) gets every committed batch that held no duplicates.
  IngestService(storage::Store& store, const edge::Authorizer& auth, edge::StreamLimits& limits,
                IngestOptions options, live::PositionTracker* tracker = nullptr);
  ~IngestService() override;

  grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* StreamSamples(
      grpc::CallbackServerContext* context) override;

  // Server shutdown: every stream stops reading, acks what it has committed and ends with
  // UNAVAILABLE ("shutting down"), so gateways resend the rest to the next server.
  void Drain();

  // Totals by gateway of every batch acknowledged so far (for /metrics).
  const edge::IngestCounters& counters() const { return counters_; }

 private:
  friend class IngestStream;
  void SweepIdle();

  storage::Store& store_;
  const edge::Authorizer& auth_;
  edge::StreamLimits& limits_;
  const IngestOptions options_;
  const ingest::IngestPolicy policy_;
  live::PositionTracker* tracker_;
  edge::IngestCounters counters_;

  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::weak_ptr<IngestStream>> streams_;  // pruned by the sweeper
  bool draining_ = false;
  bool stopping_ = false;
  std::thread sweeper_;  // closes idle streams
};

}  // namespace uwb::rpc
