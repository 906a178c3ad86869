// The single writer: a thread that owns the read-write connection and a bounded FIFO of work
// (gateway sample batches and short write tasks from the registry, calibrations, positions).
// It takes as much queued work as fits in one transaction, runs each item in its own savepoint
// (a failing item does not sink the others), commits once, then completes every item. Between
// transactions it deletes expired samples in small steps. Thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "storage/ingest.h"
#include "storage/internal/sample_insert.h"
#include "storage/internal/sqlite.h"
#include "storage/store.h"

namespace uwb::storage::internal {

// What a write task sees: the writer's connection inside an open transaction.
struct WriteContext {
  Connection& db;
  KeyInterner& keys;
  int64_t now_ns;
};
using WriteTask = std::function<absl::Status(WriteContext&)>;

class Writer {
 public:
  // Takes a migrated read-write connection.
  Writer(std::unique_ptr<Connection> db, const StoreOptions& options,
         std::function<int64_t()> now_ns);
  ~Writer();  // Close()

  // Validates on the caller's thread, then queues. `block`: wait for room (else
  // RESOURCE_EXHAUSTED). FAILED_PRECONDITION once closing.
  absl::Status Submit(IngestBatch batch, IngestCallback done, bool block);
  // Like Submit, but never blocks and never refuses for room: a batch that does not fit waits
  // (in order) beside the queue and enters it when earlier work is committed. `queued` runs once
  // it is in the queue — at once on this thread, or later on the writer thread — so an
  // event-driven caller knows when to accept more. Waiting batches are committed on Close too.
  absl::Status SubmitWhenRoom(IngestBatch batch, IngestCallback done, std::function<void()> queued);
  // Queues a task (not counted against the sample capacity: tasks are small and must not starve
  // behind backpressure) and waits for its commit.
  absl::Status Run(WriteTask task);
  // Drains the queue, commits, stops the thread and checkpoints the WAL. Idempotent.
  void Close();

  StoreStats stats() const;
  // After a successful probe write: the database takes writes again.
  void ClearFailingWrites();
  // Adds rows deleted by retention tasks run through Run() to the stats.
  void CountRetention(int64_t rows);

 private:
  void CountCommitLatency(int64_t latency_ns);  // caller holds mu_
  struct Item {
    IngestBatch batch;
    int64_t submit_ns = 0;
    IngestCallback done;
    WriteTask task;  // set for tasks, empty for sample batches
    std::function<void(absl::Status)> task_done;
    int64_t samples = 0;
    std::function<void()> queued;  // SubmitWhenRoom's
  };

  bool HasRoom(int64_t samples) const;  // caller holds mu_
  // Moves waiting batches that now fit into the queue; returns their `queued` callbacks.
  std::vector<std::function<void()>> AdmitWaiting();  // caller holds mu_
  void Enqueue(Item item);                            // caller holds mu_
  void Loop();
  void Commit(std::deque<Item>& items);
  void RetentionStep();
  void CheckpointOnClose();

  std::unique_ptr<Connection> db_;
  KeyInterner keys_;
  const StoreOptions options_;
  const std::function<int64_t()> now_ns_;

  // std::mutex rather than absl::Mutex: ThreadSanitizer understands it with Debian's
  // uninstrumented Abseil, so the concurrency tests can run under TSAN.
  mutable std::mutex mu_;
  std::condition_variable work_cv_;  // the writer waits for items or closing
  std::condition_variable room_cv_;  // blocked submitters wait for capacity
  // Guarded by mu_:
  std::deque<Item> queue_;
  std::deque<Item> waiting_;      // SubmitWhenRoom batches that did not fit yet, in order
  int64_t pending_capacity_ = 0;  // samples in queue_, counted against the capacity
  int64_t queued_samples_ = 0;    // queued, or in the open transaction
  int64_t queued_batches_ = 0;
  bool closing_ = false;
  StoreStats stats_;

  // Writer thread only.
  std::chrono::steady_clock::time_point next_retention_ =
      std::chrono::steady_clock::time_point::min();
  std::thread thread_;
};

}  // namespace uwb::storage::internal
