#include "storage/internal/writer.h"

#include <pthread.h>

#include <algorithm>
#include <future>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"
#include "storage/internal/retention.h"

namespace uwb::storage::internal {
namespace {

// SQLite rolls a transaction back by itself on some errors (I/O, full disk, corruption); then
// nothing more can be done inside it.
bool TransactionAlive(Connection& db) { return sqlite3_get_autocommit(db.get()) == 0; }

// Errors of the database itself (full disk, read-only or corrupt file, I/O) rather than of the
// item written: they make the store unhealthy until a write succeeds again.
bool IsStorageFault(const absl::Status& status) {
  switch (status.code()) {
    case absl::StatusCode::kUnavailable:
    case absl::StatusCode::kResourceExhausted:
    case absl::StatusCode::kDataLoss:
    case absl::StatusCode::kInternal:
      return true;
    default:
      return false;
  }
}

absl::Status RunPrepared(Connection& db, const std::string& sql) {
  UWB_ASSIGN_OR_RETURN(Statement * stmt, db.Prepare(sql));
  return stmt->Run(sql);
}

}  // namespace

Writer::Writer(std::unique_ptr<Connection> db, const StoreOptions& options,
               std::function<int64_t()> now_ns)
    : db_(std::move(db)),
      keys_(*db_, static_cast<size_t>(options.key_cache_ids)),
      options_(options),
      now_ns_(std::move(now_ns)) {
  thread_ = std::thread([this] {
    pthread_setname_np(pthread_self(), "uwb-store");  // for top -H and perf
    Loop();
  });
}

Writer::~Writer() { Close(); }

absl::Status Writer::Submit(IngestBatch batch, IngestCallback done, bool block) {
  UWB_RETURN_IF_ERROR(ValidateBatch(batch));
  const int64_t n = static_cast<int64_t>(batch.samples.size());
  const int64_t submit_ns = now_ns_();
  std::unique_lock lock(mu_);
  auto has_room = [this, n] { return HasRoom(n); };
  if (!has_room()) {
    if (!block) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "write queue is full (", pending_capacity_, " samples waiting, capacity ",
          options_.queue_capacity_samples, "); retry after earlier batches are acknowledged"));
    }
    room_cv_.wait(lock, has_room);
  }
  if (closing_) return absl::FailedPreconditionError("store is closing; batch not accepted");
  Enqueue(Item{std::move(batch), submit_ns, std::move(done), {}, {}, n, {}});
  return absl::OkStatus();
}

void Writer::Enqueue(Item item) {
  pending_capacity_ += item.samples;
  queued_samples_ += item.samples;
  ++queued_batches_;
  queue_.push_back(std::move(item));
  work_cv_.notify_one();
}

absl::Status Writer::SubmitWhenRoom(IngestBatch batch, IngestCallback done,
                                    std::function<void()> queued) {
  UWB_RETURN_IF_ERROR(ValidateBatch(batch));
  const int64_t n = static_cast<int64_t>(batch.samples.size());
  Item item{std::move(batch), now_ns_(), std::move(done), {}, {}, n, {}};
  {
    std::lock_guard lock(mu_);
    if (closing_) return absl::FailedPreconditionError("store is closing; batch not accepted");
    if (!waiting_.empty() || !HasRoom(n)) {  // behind earlier waiters, never past them
      item.queued = std::move(queued);
      waiting_.push_back(std::move(item));
      return absl::OkStatus();
    }
    Enqueue(std::move(item));
  }
  if (queued) queued();
  return absl::OkStatus();
}

std::vector<std::function<void()>> Writer::AdmitWaiting() {
  std::vector<std::function<void()>> admitted;
  while (!waiting_.empty() && HasRoom(waiting_.front().samples)) {
    Item item = std::move(waiting_.front());
    waiting_.pop_front();
    if (item.queued) admitted.push_back(std::move(item.queued));
    Enqueue(std::move(item));
  }
  return admitted;
}

bool Writer::HasRoom(int64_t samples) const {
  // Room when the batch fits, or when nothing is waiting (an oversized batch goes alone).
  return closing_ || pending_capacity_ == 0 ||
         pending_capacity_ + samples <= options_.queue_capacity_samples;
}

absl::Status Writer::Run(WriteTask task) {
  std::promise<absl::Status> promise;
  std::future<absl::Status> future = promise.get_future();
  {
    std::lock_guard lock(mu_);
    if (closing_) return absl::FailedPreconditionError("store is closing; write not accepted");
    Item item;
    item.task = std::move(task);
    item.task_done = [&promise](absl::Status status) { promise.set_value(std::move(status)); };
    queue_.push_back(std::move(item));
  }
  work_cv_.notify_one();
  return future.get();
}

void Writer::Close() {
  std::vector<std::function<void()>> admitted;
  {
    std::lock_guard lock(mu_);
    closing_ = true;
    admitted = AdmitWaiting();  // HasRoom is true once closing: every waiting batch is committed
  }
  work_cv_.notify_all();
  room_cv_.notify_all();
  for (auto& queued : admitted) queued();
  if (thread_.joinable()) {
    thread_.join();
    CheckpointOnClose();
  }
}

StoreStats Writer::stats() const {
  std::lock_guard lock(mu_);
  StoreStats stats = stats_;
  stats.queue_samples = queued_samples_;
  stats.queue_batches = queued_batches_;
  return stats;
}

void Writer::ClearFailingWrites() {
  std::lock_guard lock(mu_);
  stats_.failing_writes = 0;
  stats_.last_write_error.clear();
}

void Writer::CountCommitLatency(int64_t latency_ns) {
  const double seconds = static_cast<double>(latency_ns) * 1e-9;
  const auto bound =
      std::lower_bound(kCommitLatencyBoundsS.begin(), kCommitLatencyBoundsS.end(), seconds);
  ++stats_.commit_latency_counts[static_cast<size_t>(bound - kCommitLatencyBoundsS.begin())];
  stats_.commit_latency_sum_s += seconds;
}

void Writer::CountRetention(int64_t rows) {
  std::lock_guard lock(mu_);
  stats_.retention_deleted += rows;
}

void Writer::Loop() {
  const bool retention = options_.sample_retention_ns > 0;
  for (;;) {
    std::deque<Item> items;
    std::vector<std::function<void()>> admitted;  // SubmitWhenRoom batches now queued
    {
      std::unique_lock lock(mu_);
      auto has_work = [this] { return closing_ || !queue_.empty(); };
      if (retention) {
        work_cv_.wait_until(lock, next_retention_, has_work);
      } else {
        work_cv_.wait(lock, has_work);
      }
      if (closing_ && queue_.empty()) break;
      // Whole items, in order, up to the transaction bound (always at least one).
      int64_t samples = 0;
      while (!queue_.empty() && (items.empty() || samples + queue_.front().samples <=
                                                      options_.max_transaction_samples)) {
        samples += queue_.front().samples;
        items.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      pending_capacity_ -= samples;
      admitted = AdmitWaiting();
    }
    room_cv_.notify_all();
    for (auto& queued : admitted) queued();
    if (!items.empty()) Commit(items);
    if (retention && std::chrono::steady_clock::now() >= next_retention_) RetentionStep();
  }
}

void Writer::Commit(std::deque<Item>& items) {
  const int64_t now_ns = now_ns_();
  std::vector<absl::StatusOr<IngestResult>> results(items.size(), IngestResult{});
  absl::flat_hash_set<int32_t> gateways_seen;
  bool rolled_back_any = false;

  absl::Status txn = RunPrepared(*db_, "BEGIN IMMEDIATE");
  for (size_t k = 0; txn.ok() && k < items.size(); ++k) {
    Item& item = items[k];
    absl::Status status = RunPrepared(*db_, "SAVEPOINT item");
    if (status.ok()) {
      if (item.task) {
        WriteContext context{*db_, keys_, now_ns};
        status = item.task(context);
      } else {
        results[k] = InsertBatch(*db_, keys_, item.batch, item.submit_ns, now_ns);
        status = results[k].status();
        if (status.ok()) {
          absl::StatusOr<int32_t> gateway = keys_.Gateway(item.batch.gateway, now_ns);
          if (gateway.ok()) gateways_seen.insert(*gateway);
        }
      }
    }
    db_->ResetActiveStatements();
    if (!TransactionAlive(*db_)) {
      txn = status.ok() ? absl::InternalError("transaction ended unexpectedly") : status;
      break;
    }
    if (!status.ok()) {
      rolled_back_any = true;
      results[k] = status;
      txn = RunPrepared(*db_, "ROLLBACK TO item");
    }
    if (txn.ok()) txn = RunPrepared(*db_, "RELEASE item");
  }
  if (txn.ok() && !gateways_seen.empty()) {
    absl::StatusOr<Statement*> touch =
        db_->Prepare("UPDATE gateways SET last_seen_ns = ?1 WHERE key = ?2");
    txn = touch.status();
    for (int32_t gateway : gateways_seen) {
      if (!txn.ok()) break;
      (*touch)->Bind(1, now_ns);
      (*touch)->Bind(2, int64_t{gateway});
      txn = (*touch)->Run("update gateway last_seen");
    }
  }
  if (txn.ok()) txn = RunPrepared(*db_, "COMMIT");
  if (!txn.ok()) {
    if (TransactionAlive(*db_)) RunPrepared(*db_, "ROLLBACK").IgnoreError();
    rolled_back_any = true;
    txn =
        absl::Status(txn.code(), absl::StrCat("write transaction not committed: ", txn.message()));
  }
  if (rolled_back_any) keys_.Clear();  // keys created in a rolled-back scope no longer exist

  // A transaction that died (SQLITE_FULL rolls it back whole) takes down the tasks grouped with
  // the item that failed: each task that did not fail itself runs again, alone, so an operator's
  // change (e.g. raising the size limit of a full database) does not fail for a gateway's batch
  // that did not fit. Batches are not retried here: their gateways resend them.
  std::vector<bool> ran_alone(items.size(), false);
  if (!txn.ok()) {
    for (size_t k = 0; k < items.size(); ++k) {
      if (!items[k].task || !results[k].ok()) continue;
      absl::Status alone = RunPrepared(*db_, "BEGIN IMMEDIATE");
      if (alone.ok()) {
        WriteContext context{*db_, keys_, now_ns};
        alone = items[k].task(context);
      }
      db_->ResetActiveStatements();
      if (alone.ok()) alone = RunPrepared(*db_, "COMMIT");
      if (!alone.ok()) {
        if (TransactionAlive(*db_)) RunPrepared(*db_, "ROLLBACK").IgnoreError();
        keys_.Clear();
        results[k] = alone;
      }
      ran_alone[k] = true;
    }
  }

  // Completion only now: every OK result below is durable at the configured level.
  int64_t samples = 0, batches = 0;
  absl::Status fault = IsStorageFault(txn) ? txn : absl::OkStatus();
  const int64_t committed_ns = now_ns_();
  {
    std::lock_guard lock(mu_);
    for (size_t k = 0; k < items.size(); ++k) {
      if (!txn.ok() && results[k].ok() && !ran_alone[k]) results[k] = txn;
      if (fault.ok() && IsStorageFault(results[k].status())) fault = results[k].status();
      if (items[k].task) continue;
      samples += items[k].samples;
      ++batches;
      if (results[k].ok()) {
        stats_.samples_inserted += results[k]->inserted;
        stats_.samples_duplicate += results[k]->duplicates;
        stats_.samples_reused_seq += results[k]->reused_seq;
        ++stats_.batches_committed;
        CountCommitLatency(std::max<int64_t>(0, committed_ns - items[k].submit_ns));
      } else {
        ++stats_.batches_failed;
      }
    }
    queued_samples_ -= samples;
    queued_batches_ -= batches;
    if (txn.ok()) {
      ++stats_.transactions;
      stats_.last_commit_ns = now_ns;
    }
    // Healthy again only when samples were committed: a small task may still fit where the
    // gateways' batches do not (a nearly full disk). Store::ProbeWrite also clears it.
    if (!fault.ok()) {
      ++stats_.failing_writes;
      stats_.last_write_error = std::string(fault.message());
      stats_.last_failed_samples = samples;
    } else if (txn.ok() && batches > 0) {
      stats_.failing_writes = 0;
      stats_.last_write_error.clear();
    }
  }
  for (size_t k = 0; k < items.size(); ++k) {
    if (items[k].task) {
      items[k].task_done(results[k].status());
    } else if (items[k].done) {
      items[k].done(std::move(results[k]));
    }
  }
}

void Writer::RetentionStep() {
  const int64_t cutoff_ns = now_ns_() - options_.sample_retention_ns;
  int64_t deleted = 0;
  absl::Status status = RunPrepared(*db_, "BEGIN IMMEDIATE");
  if (status.ok()) {
    absl::StatusOr<int64_t> step =
        DeleteExpiredSamples(*db_, cutoff_ns, options_.retention_step_rows);
    status = step.status();
    if (step.ok()) deleted = *step;
  }
  if (status.ok()) status = RunPrepared(*db_, "COMMIT");
  if (!status.ok()) {
    if (TransactionAlive(*db_)) RunPrepared(*db_, "ROLLBACK").IgnoreError();
    deleted = 0;
  }
  // A full step means more may be left: come back right after the next ingest transaction.
  const bool more = status.ok() && deleted >= options_.retention_step_rows;
  const auto now = std::chrono::steady_clock::now();
  next_retention_ = more ? now : now + std::chrono::nanoseconds(options_.retention_interval_ns);
  if (deleted > 0) {
    std::lock_guard lock(mu_);
    stats_.retention_deleted += deleted;
  }
}

// After the final commit: copy the WAL into the database file and truncate it, so that after a
// clean stop the .db file alone holds everything (a plain copy of it is complete). SQLite does
// this by itself only when the last connection of every process closes; our readers, or another
// process reading the file, would keep it from happening. A failure loses nothing: the WAL is
// still there and the next open recovers it.
void Writer::CheckpointOnClose() {
  db_->ResetActiveStatements();
  db_->Exec("PRAGMA wal_checkpoint(TRUNCATE)").IgnoreError();
}

}  // namespace uwb::storage::internal
