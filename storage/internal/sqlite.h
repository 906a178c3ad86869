// Thin RAII layer over the sqlite3 C API: connections, prepared statements with a per-connection
// cache, and SQLite result codes mapped to absl::Status (busy -> UNAVAILABLE, corrupt ->
// DATA_LOSS, not a database -> FAILED_PRECONDITION). A Connection and its statements belong to
// one thread at a time (connections are opened with SQLITE_OPEN_NOMUTEX).
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace uwb::storage::internal {

// `what` says what was being done, e.g. "insert sample"; the result names SQLite's message.
absl::Status SqliteStatus(sqlite3* db, int rc, const std::string& what);

class Statement {
 public:
  Statement() = default;
  explicit Statement(sqlite3_stmt* stmt) : stmt_(stmt) {}
  Statement(Statement&& other) noexcept : stmt_(other.stmt_) { other.stmt_ = nullptr; }
  Statement& operator=(Statement&& other) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  ~Statement();

  sqlite3_stmt* get() const { return stmt_; }
  // Resets for re-execution and clears the bindings.
  void Reset();

  // Parameters are 1-based, like SQLite's.
  void Bind(int index, int64_t value) { sqlite3_bind_int64(stmt_, index, value); }
  void Bind(int index, double value) { sqlite3_bind_double(stmt_, index, value); }
  void Bind(int index, const std::string& value);  // SQLITE_TRANSIENT: value may go away
  void BindNull(int index) { sqlite3_bind_null(stmt_, index); }
  void Bind(int index, const std::optional<int64_t>& value);
  void Bind(int index, const std::optional<double>& value);

  // true while rows come, false when done; errors name `what`.
  absl::StatusOr<bool> Step(const std::string& what);
  // Steps to completion and resets (statements without rows).
  absl::Status Run(const std::string& what);

  int64_t Int(int column) const { return sqlite3_column_int64(stmt_, column); }
  double Double(int column) const { return sqlite3_column_double(stmt_, column); }
  bool IsNull(int column) const { return sqlite3_column_type(stmt_, column) == SQLITE_NULL; }
  std::string Text(int column) const;
  std::optional<int64_t> OptionalInt(int column) const;
  std::optional<double> OptionalDouble(int column) const;

 private:
  sqlite3_stmt* stmt_ = nullptr;
};

class Connection {
 public:
  // flags: SQLITE_OPEN_READONLY or SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE; NOMUTEX is added.
  static absl::StatusOr<std::unique_ptr<Connection>> Open(const std::string& path, int flags,
                                                          int busy_timeout_ms);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  sqlite3* get() const { return db_; }
  const std::string& path() const { return path_; }

  // Runs one or more statements without results.
  absl::Status Exec(const std::string& sql);
  // A prepared statement kept for the connection's life, reset and ready to bind.
  absl::StatusOr<Statement*> Prepare(const std::string& sql);
  // Resets every statement still stepping (an early return mid-scan), which COMMIT requires.
  void ResetActiveStatements();
  // Reads a PRAGMA (or any single integer query).
  absl::StatusOr<int64_t> QueryInt(const std::string& sql);

 private:
  Connection(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  sqlite3* db_;
  std::string path_;
  absl::flat_hash_map<std::string, std::unique_ptr<Statement>> cache_;
};

// PRAGMA max_page_count for a size limit in bytes (0: SQLite's own maximum).
absl::Status SetMaxPageCount(Connection& db, int64_t max_size_bytes);

}  // namespace uwb::storage::internal
