// A gateway's side of Ingest.StreamSamples: samples are grouped into batches and delivered at
// least once — a batch stays buffered until the server acknowledges its commit; on any stream
// failure the client reconnects with exponential backoff and resends every unacknowledged batch
// in order (the server's (gateway, seq) dedupe makes storage exactly-once). Memory is bounded:
// Add blocks while `max_buffered_batches` await their ack. A partial batch is sent after
// `linger`. Thread-safe; two background threads (the stream, the linger timer).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/connection.h"
#include "server/core/ranging_sample.h"

namespace uwb::client {

// One failed stream that GatewayStream will retry; what a CLI prints as one line per retry.
struct RetryEvent {
  absl::Status status;  // how the stream ended, e.g. UNAVAILABLE with the database's reason
  int attempt = 0;      // failed connections in a row, from 1
  std::chrono::milliseconds backoff{0};  // wait before the next attempt
  size_t unacked_batches = 0;            // to be resent
};

// "gateway G: stream ended (UNAVAILABLE: ...); retry 2 in 0.4 s, 3 batches to resend".
std::string DescribeRetry(const std::string& gateway, const RetryEvent& event);

struct GatewayOptions {
  std::string gateway_id;
  int batch_size = 500;  // samples per SampleBatch
  // A partial batch is sent once its first sample has waited this long, full or not, so a slow
  // gateway's samples (and the live fixes made from them) do not wait for a batch to fill.
  // 0: only full batches are sent, and what Flush/Close sends.
  std::chrono::milliseconds linger{20};
  // Batches sent and not yet acknowledged: 64 of 500 match the server's default window
  // (--max-in-flight-samples 32768), enough to keep its group commits large.
  int max_in_flight = 64;
  int max_buffered_batches = 128;  // Add blocks beyond this many unacknowledged batches
  std::chrono::milliseconds initial_backoff{100};
  std::chrono::milliseconds max_backoff{5000};
  int max_reconnects = -1;  // -1: retry forever; otherwise give up (Flush fails) after this many
  // Called on the stream's thread for every failure that will be retried (never for the last
  // one, which Flush returns); keep it short.
  std::function<void(const RetryEvent&)> on_retry;
  // Called on the stream's thread after each batch is acknowledged (committed), with the tags
  // given to Add for its samples, in order; keep it short and do not call this GatewayStream.
  std::function<void(const std::vector<int64_t>& tags)> on_acked;
};

struct Rejection {
  int64_t tag = 0;  // what the caller passed to Add (e.g. a CSV line number)
  std::string field;
  std::string reason;
};

struct IngestTotals {
  int64_t samples_acked = 0;
  int64_t accepted = 0;
  int64_t duplicates = 0;
  int64_t rejected = 0;
  int64_t reused_seq = 0;  // of accepted: seqs the gateway had used for other exchanges
  int64_t batches_acked = 0;
  int64_t reconnects = 0;
  std::vector<Rejection> rejections;  // the first 1000
};

class GatewayStream {
 public:
  GatewayStream(Connection connection, GatewayOptions options);
  ~GatewayStream();  // Close()s
  GatewayStream(const GatewayStream&) = delete;
  GatewayStream& operator=(const GatewayStream&) = delete;

  // Buffers a sample; `tag` comes back with its rejection, if any. Fails once the stream has
  // failed for good (bad credentials, a malformed batch, reconnects exhausted).
  absl::Status Add(const RangingSample& sample, int64_t tag = 0);
  // Sends the partial batch and waits until every batch is acknowledged.
  absl::Status Flush();
  // Flush, then end the stream.
  absl::Status Close();

  IngestTotals totals() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace uwb::client
