#include "storage/internal/backup.h"

#include <errno.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"
#include "storage/internal/db_file.h"
#include "storage/internal/schema.h"

namespace uwb::storage::internal {

absl::Status VacuumInto(Connection& db, const std::string& target) {
  // Created here, empty, so that the copy has our mode whatever the umask (VACUUM INTO accepts an
  // empty file), and O_EXCL so that an existing file is refused rather than overwritten.
  const int fd = open(target.c_str(), O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, kDbFileMode);
  if (fd < 0) {
    const int error = errno;
    if (error == EEXIST) {
      return absl::AlreadyExistsError(absl::StrCat(
          "backup file '", target, "' already exists; a backup never overwrites a file"));
    }
    return absl::UnavailableError(
        absl::StrCat("cannot create backup file '", target, "': ", std::strerror(error)));
  }
  const bool moded = fchmod(fd, kDbFileMode) == 0;
  close(fd);
  absl::Status status =
      moded ? absl::OkStatus()
            : absl::UnavailableError(absl::StrCat("cannot set mode 0600 on '", target, "'"));
  if (status.ok()) {
    // Not through the statement cache: a one-off on a pooled connection.
    sqlite3_stmt* stmt = nullptr;
    int rc = sqlite3_prepare_v2(db.get(), "VACUUM INTO ?1", -1, &stmt, nullptr);
    if (rc == SQLITE_OK) {
      sqlite3_bind_text(stmt, 1, target.c_str(), -1, SQLITE_TRANSIENT);
      rc = sqlite3_step(stmt);
    }
    status = SqliteStatus(db.get(), rc, absl::StrCat("copy the database into '", target, "'"));
    sqlite3_finalize(stmt);
  }
  // SQLite does not fsync the output of VACUUM INTO.
  if (status.ok()) status = SyncFileAndFolder(target);
  if (!status.ok()) {
    std::error_code ignored;
    std::filesystem::remove(target, ignored);
  }
  return status;
}

absl::StatusOr<BackupInfo> DescribeBackup(const std::string& path) {
  UWB_ASSIGN_OR_RETURN(std::unique_ptr<Connection> copy,
                       Connection::Open(path, SQLITE_OPEN_READONLY, 2000));
  BackupInfo info;
  info.path = path;
  std::error_code error;
  info.bytes = static_cast<int64_t>(std::filesystem::file_size(path, error));
  if (error) {
    return absl::UnavailableError(absl::StrCat("cannot stat '", path, "': ", error.message()));
  }
  UWB_ASSIGN_OR_RETURN(info.schema_version, copy->QueryInt("PRAGMA user_version"));
  UWB_ASSIGN_OR_RETURN(info.samples, copy->QueryInt("SELECT count(*) FROM samples"));
  UWB_ASSIGN_OR_RETURN(info.calibration_jobs,
                       copy->QueryInt("SELECT count(*) FROM calibration_jobs"));
  UWB_ASSIGN_OR_RETURN(info.devices, copy->QueryInt("SELECT count(*) FROM devices"));
  return info;
}

absl::StatusOr<std::string> BackupBeforeMigration(Connection& db, int64_t from_version) {
  const std::string base = absl::StrCat(db.path(), ".pre-v", kSchemaVersion, ".bak");
  std::string target = base;
  // An earlier upgrade attempt may have left one: keep it, it may be the only good copy.
  for (int k = 2; std::filesystem::exists(target); ++k) target = absl::StrCat(base, ".", k);
  if (absl::Status s = VacuumInto(db, target); !s.ok()) {
    return absl::Status(s.code(),
                        absl::StrCat("database '", db.path(), "' has schema version ", from_version,
                                     " and was not migrated: the backup "
                                     "before migration failed: ",
                                     s.message()));
  }
  return target;
}

}  // namespace uwb::storage::internal
