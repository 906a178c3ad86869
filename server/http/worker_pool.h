// The HTTP listener's workers: a fixed set of threads running handlers that may block (gRPC
// calls into the services), fed by a bounded queue so that a burst beyond what they can take is
// refused at once (503) rather than queued without limit. Thread-safe.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace uwb::http {

class WorkerPool {
 public:
  WorkerPool(int threads, size_t max_queued);
  ~WorkerPool();

  // False when `max_queued` tasks already wait (or the pool stopped): the caller refuses.
  bool TrySubmit(std::function<void()> task);
  // Tasks not started are dropped; waits for the running ones.
  void Stop();

 private:
  void Run();

  const size_t max_queued_;
  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<std::function<void()>> queue_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace uwb::http
