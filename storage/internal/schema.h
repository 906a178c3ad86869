// The database schema and its versioned migrations (PRAGMA user_version), and the check that a
// file is ours before anything writes to it. Version 1 is the first released schema; version 2
// stores the raw ADS-TWR ToF per sample (back-filled) and the per-device "resolved" flag; 3 lets
// standard errors be NULL; 4 dedupes on (gateway, seq, content hash) (schema.cc says why); 5 stores
// each calibration job's verdict; 6 each position's quality, excluded anchors and 1-sigma
// uncertainty; 7 zones (polygons), zone events and current zone occupancy; 8 the tracking
// filter's estimate beside a fix; 9 the whole calibration result (excluded pairs, counts).
// Functions take a Connection owned by the calling thread.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "storage/internal/sqlite.h"

namespace uwb::storage::internal {

inline constexpr int kSchemaVersion = 9;
// PRAGMA application_id of our files, "UWB1": tells our databases from other applications'.
inline constexpr int32_t kApplicationId = 0x55574231;

// OK when `path` does not exist, is empty, is an empty SQLite database, or is ours with a
// schema version <= kSchemaVersion. Otherwise FAILED_PRECONDITION (not SQLite, another
// application's, newer schema) or DATA_LOSS (corrupt). Opens the file read-only, if at all.
absl::Status InspectExistingFile(const std::string& path);

// Applies migrations (current, target] on a read-write connection, each in its own IMMEDIATE
// transaction, re-checking the version inside it. FAILED_PRECONDITION for a newer schema.
absl::Status Migrate(Connection& db, int target_version = kSchemaVersion);

// SQL functions for the back-fills: uwb_ads_tof_ticks(poll_tx, poll_rx, resp_tx, resp_rx,
// final_tx, final_rx) (v2), uwb_content_hash(initiator, responder, six timestamps) and
// uwb_derived_seq(time_ns, poll_tx) (v4) — the same functions the writer uses.
absl::Status RegisterFunctions(Connection& db);

}  // namespace uwb::storage::internal
