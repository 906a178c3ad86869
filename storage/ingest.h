// Ingest types: a gateway's batch of ranging samples and what its commit reported.
// Ingest is idempotent per exchange: a sample with the same gateway, seq and content as a stored
// one is a resend, counted as a duplicate and never stored twice. The same seq with other content
// is a new exchange (a gateway that restarted its numbering): stored, and counted as a warning.
// Samples without seq get one derived from their content, so resending them is idempotent too.
// Plain value types; thread-compatible.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/core/ranging_sample.h"

namespace uwb::storage {

struct IngestBatch {
  // The sending gateway, required. Each sample's own `gateway` must be empty or equal to it.
  std::string gateway;
  // Already validated by the server (ValidateSample). The store only rejects what would
  // corrupt its rows: empty device ids, timestamps wider than 40 bits, seq above
  // kMaxGatewaySeq.
  // A sample without time_ns is stamped with the store's clock at submission.
  std::vector<RangingSample> samples;
};

// Known once the transaction holding the batch has committed.
struct IngestResult {
  int64_t inserted = 0;    // new rows
  int64_t duplicates = 0;  // the same exchange already stored, or repeated within the batch
  // Of `inserted`: samples whose (gateway, seq) was already stored with other content — the
  // gateway restarted its numbering, or two logs share a gateway name. Stored; worth a warning.
  int64_t reused_seq = 0;
  friend bool operator==(const IngestResult&, const IngestResult&) = default;
};

// Runs on the writer thread after COMMIT (or with the error that prevented it): keep it short,
// never call back into the store's blocking writes from it.
using IngestCallback = std::function<void(absl::StatusOr<IngestResult>)>;

}  // namespace uwb::storage
