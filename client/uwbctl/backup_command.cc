// uwbctl backup FILE [--force]: a consistent copy of the server's database, taken while ingest
// runs (Admin.Backup), written atomically to FILE; prints its size and contents.
#include <iostream>

#include "absl/strings/str_format.h"
#include "client/backup.h"
#include "client/uwbctl/command.h"

namespace uwb::uwbctl {
namespace {

absl::Status Backup(const Context& c) {
  if (c.words.size() != 1) {
    return absl::InvalidArgumentError("expected one FILE to write the backup to (e.g. uwb.db.bak)");
  }
  absl::StatusOr<client::BackupSummary> s =
      client::DownloadBackup(c.connection, c.words[0], c.flags->Bool("force"));
  if (!s.ok()) return s.status();
  if (c.json) {
    std::cout << absl::StrFormat(
        "{\"file\":%s,\"bytes\":%d,\"schema_version\":%d,\"samples\":%d,"
        "\"calibration_jobs\":%d,\"devices\":%d,\"snapshot_ns\":\"%d\",\"sha256\":%s}\n",
        JsonQuote(s->path), s->bytes, s->schema_version, s->samples, s->calibration_jobs,
        s->devices, s->snapshot_ns, JsonQuote(s->sha256_hex));
  } else {
    std::cout << absl::StrFormat(
        "%s: %d bytes (%.1f MiB), schema v%d: %d samples, %d calibration jobs, %d devices; "
        "sha256 %s\n",
        s->path, s->bytes, static_cast<double>(s->bytes) / (1 << 20), s->schema_version, s->samples,
        s->calibration_jobs, s->devices, s->sha256_hex);
  }
  return absl::OkStatus();
}

}  // namespace

std::vector<Command> BackupCommands() {
  return {{"backup",
           "FILE [--force]",
           "a consistent copy of the server's database (operator), written atomically to FILE",
           {{"force", "", "replace FILE if it exists", true}},
           Backup}};
}

}  // namespace uwb::uwbctl
