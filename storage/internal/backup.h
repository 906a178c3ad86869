// Consistent copies of the database with VACUUM INTO: Store::Backup (a snapshot of a running
// store from a read connection, ingest goes on) and the copy taken before a schema migration.
// Functions take a Connection owned by the calling thread.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "storage/internal/sqlite.h"
#include "storage/store.h"

namespace uwb::storage::internal {

// Writes the snapshot `db` sees into the new file `target` (mode 0600, fsynced with its folder).
// ALREADY_EXISTS when `target` exists: a backup never overwrites. `db` must not be inside a
// transaction. On failure `target` is removed.
absl::Status VacuumInto(Connection& db, const std::string& target);

// Opens a finished copy read-only and reports its size and contents.
absl::StatusOr<BackupInfo> DescribeBackup(const std::string& path);

// Copies a database of an older schema to `<db>.pre-v<kSchemaVersion>.bak` (or `...bak.2`, … when
// that exists) before it is migrated; returns the path written.
absl::StatusOr<std::string> BackupBeforeMigration(Connection& db, int64_t from_version);

}  // namespace uwb::storage::internal
