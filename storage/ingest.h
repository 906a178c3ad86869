// Ingest types: a gateway's batch of ranging samples and what its commit reported.
// Batches are idempotent per (gateway, seq): a resent batch is counted as duplicates, never
// stored twice. Samples without seq cannot be recognised again and are always inserted.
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
  // Already validated by the server (ValidateIntervals). The store only rejects what would
  // corrupt its rows: empty device ids, timestamps wider than 40 bits, seq above INT64_MAX.
  // A sample without time_ns is stamped with the store's clock at submission.
  std::vector<RangingSample> samples;
};

// Known once the transaction holding the batch has committed.
struct IngestResult {
  int64_t inserted = 0;    // new rows
  int64_t duplicates = 0;  // (gateway, seq) already stored, or repeated within the batch
  friend bool operator==(const IngestResult&, const IngestResult&) = default;
};

// Runs on the writer thread after COMMIT (or with the error that prevented it): keep it short,
// never call back into the store's blocking writes from it.
using IngestCallback = std::function<void(absl::StatusOr<IngestResult>)>;

}  // namespace uwb::storage
