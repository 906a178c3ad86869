#include "storage/store.h"

#include <sqlite3.h>
#include <sys/stat.h>

#include <algorithm>
#include <filesystem>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "server/core/status_macros.h"
#include "storage/internal/backup.h"
#include "storage/internal/context.h"
#include "storage/internal/db_file.h"
#include "storage/internal/retention.h"
#include "storage/internal/schema.h"

namespace uwb::storage {
namespace {

absl::Status BadOption(const std::string& field, const std::string& value,
                       const std::string& expected) {
  return absl::InvalidArgumentError(absl::StrCat("store option ", field, " = '", value,
                                                 "' is not accepted; expected ", expected));
}

absl::Status ValidateOptions(const StoreOptions& o) {
  if (o.path.empty() || o.path == ":memory:" || o.path.rfind("file:", 0) == 0) {
    return BadOption("path", o.path,
                     "a file path (readers need a shared file: no ':memory:' or URI)");
  }
  if (o.queue_capacity_samples <= 0) {
    return BadOption("queue_capacity_samples", absl::StrCat(o.queue_capacity_samples), "> 0");
  }
  if (o.max_transaction_samples <= 0) {
    return BadOption("max_transaction_samples", absl::StrCat(o.max_transaction_samples), "> 0");
  }
  if (o.sample_retention_ns < 0) {
    return BadOption("sample_retention_ns", absl::StrCat(o.sample_retention_ns),
                     ">= 0 (0 keeps samples forever)");
  }
  if (o.retention_step_rows <= 0) {
    return BadOption("retention_step_rows", absl::StrCat(o.retention_step_rows), "> 0");
  }
  if (o.retention_interval_ns <= 0) {
    return BadOption("retention_interval_ns", absl::StrCat(o.retention_interval_ns), "> 0");
  }
  if (o.busy_timeout_ms < 0) {
    return BadOption("busy_timeout_ms", absl::StrCat(o.busy_timeout_ms), ">= 0");
  }
  if (o.max_size_bytes < 0) {
    return BadOption("max_size_bytes", absl::StrCat(o.max_size_bytes), ">= 0 (0: no limit)");
  }
  if (o.key_cache_ids < 2) {
    return BadOption("key_cache_ids", absl::StrCat(o.key_cache_ids), ">= 2");
  }
  if (o.max_idle_readers < 0) {
    return BadOption("max_idle_readers", absl::StrCat(o.max_idle_readers), ">= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> QueryText(internal::Connection& db, const std::string& sql) {
  UWB_ASSIGN_OR_RETURN(internal::Statement * stmt, db.Prepare(sql));
  UWB_ASSIGN_OR_RETURN(bool row, stmt->Step(sql));
  std::string value = row ? stmt->Text(0) : "";
  stmt->Reset();
  return value;
}

// `migration_backup` receives the path of the copy made before migrating an older schema.
absl::StatusOr<std::unique_ptr<internal::Connection>> OpenWriterConnection(
    const StoreOptions& options, std::string* migration_backup) {
  UWB_ASSIGN_OR_RETURN(
      std::unique_ptr<internal::Connection> db,
      internal::Connection::Open(options.path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE,
                                 options.busy_timeout_ms));
  // SQLite quietly opens a write-protected file read-only; CheckWritable cannot see every case
  // (root passes access() on a 0400 file, but a read-only mount or attribute still refuses).
  if (sqlite3_db_readonly(db->get(), "main") == 1) {
    return absl::FailedPreconditionError(absl::StrCat(
        "database '", options.path,
        "' can only be opened read-only by this process (write-protected file, folder or file "
        "system); the store must write every sample it acknowledges. Make it writable."));
  }
  // WAL: readers keep their snapshot while the writer commits, and a commit is one append
  // (plus one fsync with FULL) instead of a rollback journal's several.
  UWB_ASSIGN_OR_RETURN(std::string mode, QueryText(*db, "PRAGMA journal_mode = WAL"));
  if (mode != "wal") {
    return absl::FailedPreconditionError(absl::StrCat(
        "database '", options.path, "' cannot use WAL (journal_mode is '", mode,
        "'); the store needs WAL for concurrent readers (is the folder on a network share?)"));
  }
  const char* synchronous = options.durability == Durability::kFull ? "FULL" : "NORMAL";
  UWB_RETURN_IF_ERROR(db->Exec(absl::StrCat(
      "PRAGMA synchronous = ", synchronous,
      "; PRAGMA foreign_keys = ON"
      // The sample indexes' hot pages and the key tables stay cached across transactions.
      "; PRAGMA cache_size = -65536"
      // Checkpoints leave the WAL file at most this size instead of its high-water mark.
      "; PRAGMA journal_size_limit = 67108864"
      "; PRAGMA temp_store = MEMORY")));
  UWB_ASSIGN_OR_RETURN(const int64_t version, db->QueryInt("PRAGMA user_version"));
  if (version >= 1 && version < internal::kSchemaVersion) {
    // A migration rewrites tables in place; the copy is the way back if the new binary is wrong.
    UWB_ASSIGN_OR_RETURN(*migration_backup, internal::BackupBeforeMigration(*db, version));
  }
  UWB_RETURN_IF_ERROR(internal::Migrate(*db));
  UWB_RETURN_IF_ERROR(internal::SetMaxPageCount(*db, options.max_size_bytes));
  return db;
}

}  // namespace

absl::StatusOr<std::unique_ptr<Store>> Store::Open(const StoreOptions& options) {
  UWB_RETURN_IF_ERROR(ValidateOptions(options));
  const std::filesystem::path parent = std::filesystem::path(options.path).parent_path();
  if (!parent.empty()) {
    std::error_code error;
    std::filesystem::create_directories(parent, error);
    if (error) {
      return absl::UnavailableError(absl::StrCat("cannot create the database folder '",
                                                 parent.string(), "': ", error.message()));
    }
  }
  UWB_RETURN_IF_ERROR(internal::CheckWritable(options.path));
  auto context = std::make_unique<internal::StoreContext>();
  // Before anything reads the file: a second store on it must not even inspect or migrate it.
  UWB_ASSIGN_OR_RETURN(internal::DbFileLock lock, internal::DbFileLock::Acquire(options.path));
  context->lock.emplace(std::move(lock));
  UWB_RETURN_IF_ERROR(internal::InspectExistingFile(options.path));
  UWB_RETURN_IF_ERROR(internal::CreateIfMissing(options.path));
  UWB_ASSIGN_OR_RETURN(std::unique_ptr<internal::Connection> db,
                       OpenWriterConnection(options, &context->migration_backup_path));

  context->options = options;
  struct stat opened {};
  if (stat(options.path.c_str(), &opened) == 0) {
    context->file_device = static_cast<uint64_t>(opened.st_dev);
    context->file_inode = static_cast<uint64_t>(opened.st_ino);
  }
  context->now_ns = options.now_ns ? options.now_ns : [] { return absl::GetCurrentTimeNanos(); };
  context->readers = std::make_unique<internal::ReaderPool>(options.path, options.busy_timeout_ms,
                                                            options.max_idle_readers);
  // Fail now rather than at the first query if readers cannot open the file.
  UWB_RETURN_IF_ERROR(context->readers->Acquire().status());
  context->writer = std::make_unique<internal::Writer>(std::move(db), options, context->now_ns);
  return std::unique_ptr<Store>(new Store(std::move(context)));
}

Store::Store(std::unique_ptr<internal::StoreContext> context) : context_(std::move(context)) {}

Store::~Store() {
  // The writer drains first: its completions may still be running user callbacks.
  context_->writer->Close();
}

absl::Status Store::Submit(IngestBatch batch, IngestCallback done) {
  return context_->writer->Submit(std::move(batch), std::move(done), /*block=*/true);
}

absl::Status Store::TrySubmit(IngestBatch batch, IngestCallback done) {
  return context_->writer->Submit(std::move(batch), std::move(done), /*block=*/false);
}

std::future<absl::StatusOr<IngestResult>> Store::Submit(IngestBatch batch) {
  auto promise = std::make_shared<std::promise<absl::StatusOr<IngestResult>>>();
  std::future<absl::StatusOr<IngestResult>> future = promise->get_future();
  absl::Status queued = Submit(std::move(batch), [promise](absl::StatusOr<IngestResult> result) {
    promise->set_value(std::move(result));
  });
  if (!queued.ok()) promise->set_value(std::move(queued));
  return future;
}

absl::StatusOr<IngestResult> Store::Write(IngestBatch batch) {
  return Submit(std::move(batch)).get();
}

absl::Status Store::Flush() {
  // FIFO: an empty task commits after everything queued before it.
  return context_->writer->Run([](internal::WriteContext&) { return absl::OkStatus(); });
}

FleetRegistry& Store::fleet() { return context_->fleet; }
SampleReader& Store::samples() { return context_->samples; }
CalibrationStore& Store::calibrations() { return context_->calibrations; }
PositionStore& Store::positions() { return context_->positions; }
ZoneStore& Store::zones() { return context_->zones; }

absl::Status Store::SubmitWhenRoom(IngestBatch batch, IngestCallback done,
                                   std::function<void()> queued) {
  return context_->writer->SubmitWhenRoom(std::move(batch), std::move(done), std::move(queued));
}

absl::Status Store::SetMaxSizeBytes(int64_t bytes) {
  if (bytes < 0) return BadOption("max_size_bytes", absl::StrCat(bytes), ">= 0 (0: no limit)");
  return context_->writer->Run(
      [bytes](internal::WriteContext& w) { return internal::SetMaxPageCount(w.db, bytes); });
}

absl::Status Store::CheckFileIdentity() const {
  const std::string& path = context_->options.path;
  struct stat now {};
  if (stat(path.c_str(), &now) != 0) {
    return absl::DataLossError(
        absl::StrCat("the database file '", path, "' was removed while the server had it open"));
  }
  if (static_cast<uint64_t>(now.st_ino) != context_->file_inode ||
      static_cast<uint64_t>(now.st_dev) != context_->file_device) {
    return absl::DataLossError(absl::StrCat(
        "the database file '", path, "' was replaced by another file (inode ", now.st_ino,
        ", opened as ", context_->file_inode,
        ") while the server had it open: what it writes goes to the old file; stop it before "
        "restoring or moving a database (README: backups)"));
  }
  return absl::OkStatus();
}

absl::Status Store::ProbeWrite() {
  // As many bytes as the refused transaction's samples take (about 256 each stored with their
  // indexes), at least 1 MiB and at most 64 MiB, written then cleared: the probe needs fresh
  // pages (or WAL room) as that write did, so it fails while the database is full for it and
  // succeeds once it fits again. Sized to 1 MiB, it found room a transaction of many batches did
  // not, and health went SERVING between failing batches (--max-db-mb). It runs only while
  // writes fail, once per health check.
  const int64_t pad = std::clamp<int64_t>(context_->writer->stats().last_failed_samples * 256,
                                          1 << 20, int64_t{64} << 20);
  UWB_RETURN_IF_ERROR(context_->writer->Run([pad](internal::WriteContext& w) {
    UWB_ASSIGN_OR_RETURN(
        internal::Statement * upsert,
        w.db.Prepare("INSERT INTO store_probe (singleton, written_ns, pad) "
                     "VALUES (1, ?1, zeroblob(?2)) ON CONFLICT (singleton) DO UPDATE "
                     "SET written_ns = excluded.written_ns, pad = excluded.pad"));
    upsert->Bind(1, w.now_ns);
    upsert->Bind(2, pad);
    UWB_RETURN_IF_ERROR(upsert->Run("write the store probe"));
    UWB_ASSIGN_OR_RETURN(internal::Statement * clear,
                         w.db.Prepare("UPDATE store_probe SET pad = NULL"));
    return clear->Run("clear the store probe");
  }));
  context_->writer->ClearFailingWrites();
  return absl::OkStatus();
}

absl::StatusOr<int64_t> Store::RunRetention() {
  const StoreOptions& o = context_->options;
  if (o.sample_retention_ns <= 0) {
    return absl::FailedPreconditionError(
        "sample retention is off (sample_retention_ns = 0); set an age to delete samples");
  }
  const int64_t cutoff_ns = context_->now_ns() - o.sample_retention_ns;
  int64_t total = 0;
  for (;;) {
    // One short task per step: queued ingest batches commit between the steps.
    int64_t deleted = 0;
    UWB_RETURN_IF_ERROR(context_->writer->Run([&](internal::WriteContext& w) {
      UWB_ASSIGN_OR_RETURN(deleted,
                           internal::DeleteExpiredSamples(w.db, cutoff_ns, o.retention_step_rows));
      return absl::OkStatus();
    }));
    context_->writer->CountRetention(deleted);
    total += deleted;
    if (deleted < o.retention_step_rows) return total;
  }
}

absl::StatusOr<BackupInfo> Store::Backup(const std::string& path) {
  if (path.empty()) {
    return absl::InvalidArgumentError("backup path '' is not accepted; expected a file path");
  }
  // A reader's snapshot: the writer keeps committing while the copy is written.
  UWB_ASSIGN_OR_RETURN(internal::ReaderPool::Lease lease, context_->readers->Acquire());
  UWB_RETURN_IF_ERROR(internal::VacuumInto(*lease, path));
  return internal::DescribeBackup(path);
}

const std::string& Store::migration_backup_path() const { return context_->migration_backup_path; }

StoreStats Store::stats() const {
  StoreStats s = context_->writer->stats();
  s.sqlite_memory_bytes = sqlite3_memory_used();
  return s;
}
const StoreOptions& Store::options() const { return context_->options; }

}  // namespace uwb::storage
