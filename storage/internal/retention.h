// Sample retention: deletes expired samples a bounded number of rows at a time, so each step is
// a short transaction the writer can slot between ingest transactions. Writer thread only.
#pragma once

#include <cstdint>

#include "absl/status/statusor.h"
#include "storage/internal/sqlite.h"

namespace uwb::storage::internal {

// Deletes up to `max_rows` samples with time_ns < cutoff_ns (oldest first) in the caller's
// transaction; returns how many went. Fewer than max_rows means nothing older is left.
absl::StatusOr<int64_t> DeleteExpiredSamples(Connection& db, int64_t cutoff_ns, int64_t max_rows);

}  // namespace uwb::storage::internal
