// Downloads a server's database backup (Admin.Backup) into a local file atomically: the chunks
// go to FILE.partial, which is checked (byte count, SHA-256), fsynced and only then renamed to
// FILE. Thread-safe (no shared state).
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "client/connection.h"

namespace uwb::client {

struct BackupSummary {
  std::string path;  // the file written
  int64_t bytes = 0;
  int64_t schema_version = 0;
  int64_t samples = 0;
  int64_t calibration_jobs = 0;
  int64_t devices = 0;
  int64_t snapshot_ns = 0;  // server's Unix ns when the snapshot was taken
  std::string sha256_hex;
  int64_t chunks = 0;  // data messages received
};

// ALREADY_EXISTS when `path` exists and !overwrite (nothing is written); DATA_LOSS when the
// stream is short, out of order or fails its checksum (FILE is untouched, FILE.partial removed).
absl::StatusOr<BackupSummary> DownloadBackup(const Connection& connection, const std::string& path,
                                             bool overwrite);

}  // namespace uwb::client
