#include "storage/internal/reader_pool.h"

#include <utility>

#include "server/core/status_macros.h"
#include "storage/internal/schema.h"

namespace uwb::storage::internal {

absl::StatusOr<ReaderPool::Lease> ReaderPool::Acquire() {
  {
    std::lock_guard lock(mu_);
    if (!idle_.empty()) {
      std::unique_ptr<Connection> db = std::move(idle_.back());
      idle_.pop_back();
      return Lease(this, std::move(db));
    }
  }
  // Read-only: a reader bug cannot write. WAL readers need the -shm file, which the writer's
  // connection keeps alive for the store's lifetime.
  UWB_ASSIGN_OR_RETURN(std::unique_ptr<Connection> db,
                       Connection::Open(path_, SQLITE_OPEN_READONLY, busy_timeout_ms_));
  // A calibration scan touches hundreds of MB once: a bigger page cache would not help, but
  // memory-mapped reads save a copy per page.
  UWB_RETURN_IF_ERROR(db->Exec("PRAGMA mmap_size = 1073741824"));
  UWB_RETURN_IF_ERROR(RegisterFunctions(*db));
  return Lease(this, std::move(db));
}

void ReaderPool::Release(std::unique_ptr<Connection> db) {
  std::lock_guard lock(mu_);
  if (static_cast<int>(idle_.size()) < max_idle_) idle_.push_back(std::move(db));
}

}  // namespace uwb::storage::internal
