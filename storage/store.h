// The server's embedded SQLite database: one file, WAL, one writer thread that group-commits
// many gateway batches per transaction, readers on their own pooled connections.
// Store is thread-safe: every method may be called from any thread concurrently. Completions
// of Submit run on the writer thread after the commit that made the batch durable.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <future>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "storage/calibrations.h"
#include "storage/fleet.h"
#include "storage/ingest.h"
#include "storage/positions.h"
#include "storage/samples.h"
#include "storage/zones.h"

namespace uwb::storage {

enum class Durability {
  // synchronous=FULL: the WAL is fsynced at every commit, so an acknowledged batch survives
  // power loss. The default: gateways drop samples once acked, and group commit amortises the
  // fsync over every batch that was queued meanwhile.
  kFull,
  // synchronous=NORMAL: survives a crash of the process (the OS has the WAL); the last
  // transactions before a power cut may be lost. Faster when fsync is slow.
  kNormal,
};

struct StoreOptions {
  std::string path = "./data/uwb.db";  // parent folder is created; ":memory:" is refused
  Durability durability = Durability::kFull;
  // Samples waiting for the writer. Submit blocks (TrySubmit fails) above it; a batch larger
  // than the capacity is accepted alone once the queue is empty.
  int64_t queue_capacity_samples = 256 * 1024;
  // Upper bound of one group-commit transaction (whole batches are never split).
  int64_t max_transaction_samples = 64 * 1024;
  // Samples whose time_ns is older than this are deleted by the writer in steps of
  // retention_step_rows between ingest transactions. 0 keeps samples forever.
  int64_t sample_retention_ns = 0;
  int64_t retention_step_rows = 4096;
  int64_t retention_interval_ns = 60'000'000'000;  // how often the writer looks for old rows
  int busy_timeout_ms = 10'000;                    // every connection waits this long on locks
  // The largest the database file may grow, bytes (0: no limit). Past it writes fail as on a
  // full disk (RESOURCE_EXHAUSTED "database or disk is full"), well before the disk is.
  int64_t max_size_bytes = 0;
  int max_idle_readers = 4;  // pooled reader connections kept open
  // The writer's id -> key caches (devices, gateways) hold at most this many ids each, so a
  // gateway sending ever new ids cannot grow memory (~100 B an id); beyond it ids are looked up
  // in SQLite again. A fleet with more active devices than this only pays an indexed SELECT.
  int64_t key_cache_ids = 64 * 1024;
  // Unix ns for created/updated times, default sample times and the retention cutoff; called
  // from any thread. The system clock when empty.
  std::function<int64_t()> now_ns;
};

// Upper bounds, seconds, of the commit latency histogram: a batch's time from Submit to the
// COMMIT that made it durable (queueing plus the transaction), so fsync stalls show.
inline constexpr std::array<double, 12> kCommitLatencyBoundsS = {
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5};

struct StoreStats {
  int64_t queue_samples = 0;  // samples submitted, not yet committed
  int64_t queue_batches = 0;
  int64_t samples_inserted = 0;  // since Open
  int64_t samples_duplicate = 0;
  int64_t batches_committed = 0;
  int64_t batches_failed = 0;
  int64_t transactions = 0;        // write transactions committed by the writer
  int64_t samples_reused_seq = 0;  // of samples_inserted: a seq reused with other content
  int64_t retention_deleted = 0;
  int64_t last_commit_ns = 0;  // store clock, 0 before the first commit
  // Committed batches by commit latency: [k] counts those <= kCommitLatencyBoundsS[k] and above
  // the bound before; the last entry those above every bound. Not cumulative.
  std::array<int64_t, kCommitLatencyBoundsS.size() + 1> commit_latency_counts{};
  double commit_latency_sum_s = 0;
  // Write transactions in a row that the database refused (full disk, read-only or corrupt
  // file, I/O error), and the last such error; 0 and "" once a write succeeds again.
  int64_t failing_writes = 0;
  std::string last_write_error;
  // The samples of the last write transaction the database refused: ProbeWrite asks for room
  // for as many, so that it does not find a database full for them taking writes again.
  int64_t last_failed_samples = 0;
  // Heap memory SQLite holds in this process now (page caches, statements), bytes: the writer's
  // cache alone may grow to 64 MiB as the database does; it is configured, not leaked.
  int64_t sqlite_memory_bytes = 0;
};

// What Store::Backup wrote (also what the server streams and uwbctl prints).
struct BackupInfo {
  std::string path;
  int64_t bytes = 0;  // size of the copy
  int64_t schema_version = 0;
  int64_t samples = 0;
  int64_t calibration_jobs = 0;
  int64_t devices = 0;  // registered devices
};

namespace internal {
struct StoreContext;
}

class Store {
 public:
  // Creates the file (schema v1, then migrations; mode 0600) or opens and upgrades an existing
  // one, after copying an older schema to `<path>.pre-v<N>.bak` (see migration_backup_path()).
  // FAILED_PRECONDITION for a file that is not an SQLite database, another application's
  // database, a newer schema, a file or folder this process cannot write, or a database another
  // Store (in this or another process) holds open; DATA_LOSS for a corrupt one. A refused file
  // is never written.
  static absl::StatusOr<std::unique_ptr<Store>> Open(const StoreOptions& options);

  // Stops accepting work, commits everything already accepted, checkpoints the WAL into the
  // database file (so after a clean close the .db alone is complete), then closes.
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  // Queues a batch; blocks while the queue is full (backpressure for the gateway's stream).
  // INVALID_ARGUMENT for a bad batch (nothing queued), FAILED_PRECONDITION once closing.
  absl::Status Submit(IngestBatch batch, IngestCallback done);
  // Like Submit but RESOURCE_EXHAUSTED instead of blocking when the queue is full.
  absl::Status TrySubmit(IngestBatch batch, IngestCallback done);
  // Never blocks and never refuses for room: a batch that does not fit waits, in order, until
  // earlier work is committed; `queued` runs when it enters the queue (at once on this thread,
  // or later on the writer thread), so an event-driven caller knows when to read more. Errors
  // as Submit.
  absl::Status SubmitWhenRoom(IngestBatch batch, IngestCallback done, std::function<void()> queued);
  // Blocking submit; the future is ready after the commit (or holds the error).
  std::future<absl::StatusOr<IngestResult>> Submit(IngestBatch batch);
  // Submit and wait for the commit.
  absl::StatusOr<IngestResult> Write(IngestBatch batch);
  // Returns once everything submitted before the call is committed or failed.
  absl::Status Flush();
  // Changes max_size_bytes of a running store (0: no limit); a limit below the file's size
  // stops its growth there.
  absl::Status SetMaxSizeBytes(int64_t bytes);
  // Commits a one-row write through the writer: tells whether the database takes writes now
  // (after failures, nothing else may be writing to find out). Updates stats().failing_writes.
  absl::Status ProbeWrite();
  // Whether the database path still names the file this store opened: DATA_LOSS when it was
  // removed, or replaced by another file (a `mv` or a restore over a running server), whose
  // content the store's open connections would never see while it overwrote the old one.
  absl::Status CheckFileIdentity() const;

  FleetRegistry& fleet();
  SampleReader& samples();
  CalibrationStore& calibrations();
  PositionStore& positions();
  ZoneStore& zones();

  // Deletes every sample older than sample_retention_ns now, in steps that interleave with
  // ingest; returns the rows deleted. FAILED_PRECONDITION when retention is off.
  absl::StatusOr<int64_t> RunRetention();

  // Writes a consistent snapshot of the database (every commit before the call) to the new file
  // `path` while ingest goes on, from a read connection (VACUUM INTO): compact, mode 0600,
  // fsynced, a valid store on its own (no -wal). ALREADY_EXISTS when `path` exists.
  absl::StatusOr<BackupInfo> Backup(const std::string& path);
  // Where Open copied the file before migrating an older schema; empty when it did not.
  const std::string& migration_backup_path() const;

  StoreStats stats() const;
  const StoreOptions& options() const;

 private:
  explicit Store(std::unique_ptr<internal::StoreContext> context);
  std::unique_ptr<internal::StoreContext> context_;
};

}  // namespace uwb::storage
