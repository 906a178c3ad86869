// The database file as a file: the folder and file must be writable, a new file is created with
// mode 0600 before SQLite sees it, and an exclusive lock on `<db>.lock` is held for the store's
// lifetime so that a second store (another uwb-server) on the same file is refused.
// Free functions are thread-safe; a DbFileLock is owned by one Store.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace uwb::storage::internal {

// Mode of every file the store creates: the database, its -wal and -shm (SQLite gives those the
// database file's mode), the lock file and backups. Samples and tokens of a site are private.
inline constexpr unsigned kDbFileMode = 0600;

// FAILED_PRECONDITION naming the path and the reason when the database's folder, or the file if it
// exists, cannot be written by this process (a read-only store would fail at the first commit).
absl::Status CheckWritable(const std::string& db_path);

// Creates `path` with kDbFileMode when it does not exist (an existing file keeps its mode).
absl::Status CreateIfMissing(const std::string& path);

// flock(LOCK_EX | LOCK_NB) on `<db>.lock`, which holds the owner's pid for the refusal message.
class DbFileLock {
 public:
  // FAILED_PRECONDITION naming the database and the other process when it is locked.
  static absl::StatusOr<DbFileLock> Acquire(const std::string& db_path);
  DbFileLock(DbFileLock&& other) noexcept;
  DbFileLock& operator=(DbFileLock&&) = delete;
  DbFileLock(const DbFileLock&) = delete;
  ~DbFileLock();  // releases the lock; the file stays (removing it would race a new owner)

  static std::string LockPath(const std::string& db_path) { return db_path + ".lock"; }

 private:
  explicit DbFileLock(int fd) : fd_(fd) {}
  int fd_ = -1;
};

// fsync of a file and then of its folder, so a new file (or a rename into it) survives power loss.
absl::Status SyncFileAndFolder(const std::string& path);

}  // namespace uwb::storage::internal
