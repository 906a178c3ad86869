// A pool of read-only connections, so each reader (and each concurrent query) has its own and
// never shares a statement cache across threads. Idle connections are kept up to a bound;
// more are opened on demand. Thread-safe; a Lease belongs to one thread.
#pragma once

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "storage/internal/sqlite.h"

namespace uwb::storage::internal {

class ReaderPool {
 public:
  ReaderPool(std::string path, int busy_timeout_ms, int max_idle)
      : path_(std::move(path)), busy_timeout_ms_(busy_timeout_ms), max_idle_(max_idle) {}

  class Lease {
   public:
    Lease(ReaderPool* pool, std::unique_ptr<Connection> db) : pool_(pool), db_(std::move(db)) {}
    Lease(Lease&&) = default;
    Lease& operator=(Lease&&) = delete;
    ~Lease() {
      if (db_) pool_->Release(std::move(db_));
    }
    Connection& operator*() const { return *db_; }
    // Closes the connection instead of returning it (its state is unknown after an error).
    void Discard() { db_.reset(); }
    Connection* operator->() const { return db_.get(); }

   private:
    ReaderPool* pool_;
    std::unique_ptr<Connection> db_;
  };

  absl::StatusOr<Lease> Acquire();

 private:
  void Release(std::unique_ptr<Connection> db);

  const std::string path_;
  const int busy_timeout_ms_;
  const int max_idle_;
  std::mutex mu_;  // std::mutex: visible to ThreadSanitizer (see writer.h)
  std::vector<std::unique_ptr<Connection>> idle_;  // guarded by mu_
};

// Runs `body` inside one read transaction (one consistent snapshot) on a pooled connection.
template <typename Body>
auto WithReadSnapshot(ReaderPool& pool, Body&& body)
    -> decltype(body(std::declval<Connection&>())) {
  absl::StatusOr<ReaderPool::Lease> lease = pool.Acquire();
  if (!lease.ok()) return lease.status();
  Connection& db = **lease;
  if (absl::Status begin = db.Exec("BEGIN"); !begin.ok()) {
    lease->Discard();
    return begin;
  }
  auto result = body(db);
  db.ResetActiveStatements();
  // Ending a read snapshot cannot lose data; if it fails the connection is not reused.
  if (!db.Exec("COMMIT").ok()) lease->Discard();
  return result;
}

}  // namespace uwb::storage::internal
