#include "storage/internal/db_file.h"

#include <errno.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/core/status_macros.h"

namespace uwb::storage::internal {
namespace {

std::string FolderOf(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  return parent.empty() ? "." : parent.string();
}

std::string Errno(int error) { return std::strerror(error); }

std::string ModeText(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return "";
  return absl::StrFormat(" (mode %04o, owner uid %d; this process runs as uid %d)",
                         st.st_mode & 07777, st.st_uid, geteuid());
}

absl::Status SyncPath(const std::string& path, int flags) {
  const int fd = open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0)
    return absl::UnavailableError(
        absl::StrCat("cannot open '", path, "' to fsync: ", Errno(errno)));
  const int rc = fsync(fd);
  const int error = errno;
  close(fd);
  if (rc != 0) {
    return absl::UnavailableError(absl::StrCat("fsync of '", path, "' failed: ", Errno(error)));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckWritable(const std::string& db_path) {
  const std::string folder = FolderOf(db_path);
  // The folder must take the -wal, -shm and lock files (and migration backups), not only the
  // file itself. access() answers for the real uid and reports read-only file systems (EROFS).
  if (access(folder.c_str(), W_OK | X_OK) != 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "database folder '", folder, "' is not writable: ", Errno(errno), ModeText(folder),
        "; the store creates '", std::filesystem::path(db_path).filename().string(),
        "-wal', -shm and .lock files there. Make the folder writable or choose another path."));
  }
  if (access(db_path.c_str(), F_OK) == 0 && access(db_path.c_str(), R_OK | W_OK) != 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("database '", db_path, "' is not writable: ", Errno(errno), ModeText(db_path),
                     "; the store must write every sample it acknowledges. "
                     "Make it writable (chmod u+rw) or open a copy."));
  }
  return absl::OkStatus();
}

absl::Status CreateIfMissing(const std::string& path) {
  // O_EXCL: an existing file is never truncated or re-moded. The explicit fchmod makes the mode
  // independent of the umask.
  const int fd = open(path.c_str(), O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, kDbFileMode);
  if (fd < 0) {
    if (errno == EEXIST) return absl::OkStatus();
    return absl::UnavailableError(
        absl::StrCat("cannot create database '", path, "': ", Errno(errno)));
  }
  const int rc = fchmod(fd, kDbFileMode);
  const int error = errno;
  close(fd);
  if (rc != 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot set mode 0600 on '", path, "': ", Errno(error)));
  }
  return absl::OkStatus();
}

absl::StatusOr<DbFileLock> DbFileLock::Acquire(const std::string& db_path) {
  const std::string lock_path = LockPath(db_path);
  const int fd = open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, kDbFileMode);
  if (fd < 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot open the lock file '", lock_path, "': ", Errno(errno)));
  }
  if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    char pid[32] = {};
    const ssize_t n = pread(fd, pid, sizeof(pid) - 1, 0);
    close(fd);
    if (error != EWOULDBLOCK) {
      return absl::UnavailableError(absl::StrCat("cannot lock '", lock_path, "': ", Errno(error)));
    }
    const std::string owner(pid, n > 0 ? static_cast<size_t>(n) : 0);
    const std::string who = absl::StripAsciiWhitespace(owner).empty()
                                ? std::string("another process")
                                : absl::StrCat("process ", absl::StripAsciiWhitespace(owner));
    return absl::FailedPreconditionError(
        absl::StrCat("database '", db_path, "' is already in use by ", who,
                     " (it holds the lock on '", lock_path,
                     "'); only one server may open a database. Stop the other server or use "
                     "another database file."));
  }
  // The pid is only for the message above; the lock itself is the flock, released by the kernel
  // when the process dies, so a stale pid in the file never blocks anyone. Writing it may fail
  // without harm: the refusal then says "another process".
  const std::string pid = absl::StrCat(getpid(), "\n");
  const bool named = ftruncate(fd, 0) == 0 && pwrite(fd, pid.data(), pid.size(), 0) > 0;
  static_cast<void>(named);
  return DbFileLock(fd);
}

DbFileLock::DbFileLock(DbFileLock&& other) noexcept : fd_(std::exchange(other.fd_, -1)) {}

DbFileLock::~DbFileLock() {
  if (fd_ >= 0) close(fd_);  // closing the last descriptor releases the flock
}

absl::Status SyncFileAndFolder(const std::string& path) {
  UWB_RETURN_IF_ERROR(SyncPath(path, O_RDONLY));
  return SyncPath(FolderOf(path), O_RDONLY | O_DIRECTORY);
}

}  // namespace uwb::storage::internal
