// Persists published fixes off the tracker's thread: watchers get a fix as soon as it is
// solved, and the position history is appended in large batched transactions (one per
// `max_batch` fixes or whatever is queued) by this writer's own thread, so a busy store never
// holds the solver up. The queue is bounded: beyond `capacity` fixes are not stored (counted and
// logged; watchers had them). Thread-safe.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <thread>
#include <vector>

#include "server/util/rate_limiter.h"
#include "storage/store.h"

namespace uwb::live {

struct FixWriterStats {
  int64_t stored = 0;
  int64_t dropped = 0;  // queue full: published to watchers, not stored
  int64_t failed = 0;   // the store refused the append (disk full, ...): not stored
  int64_t queued = 0;   // waiting now
};

class FixWriter {
 public:
  FixWriter(storage::Store& store, size_t capacity, size_t max_batch);
  ~FixWriter();  // stores what is queued, then stops

  // Queues fixes for storage; never blocks.
  void Write(std::vector<PositionFix> fixes);
  // Waits until everything queued before the call is stored (or failed).
  void Flush();
  FixWriterStats stats() const;

 private:
  void Run();

  storage::Store& store_;
  const size_t capacity_, max_batch_;
  mutable std::mutex mu_;
  std::condition_variable cv_, done_cv_;
  std::deque<PositionFix> queue_;
  uint64_t written_ = 0, accepted_ = 0;  // fixes handed to the store / ever queued
  FixWriterStats stats_;
  bool stopping_ = false;
  LogRateLimiter failures_logged_{std::chrono::seconds(1)};  // a full disk fails every batch
  std::thread worker_;
};

}  // namespace uwb::live
