// A gate for tests to hold a server's thread at a known point (a hook the server calls, such as
// JobsOptions::on_running): threads that come to it wait until the test opens it, and the test
// can wait until they have come. Holding a thread this way replaces guessing how long the work
// behind it takes, which differs with every machine and load. Thread-safe; share it by
// shared_ptr with the hook, since the server's threads may outlive the test's scope.
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>

namespace uwb::test {

class Gate {
 public:
  // Called by the held thread: waits until Open().
  void Pass() {
    std::unique_lock lock(mu_);
    ++arrived_;
    cv_.notify_all();
    cv_.wait(lock, [&] { return open_; });
  }
  void Open() {
    std::lock_guard lock(mu_);
    open_ = true;
    cv_.notify_all();
  }
  // Waits until `n` threads have come to the gate; false if that takes longer than `limit` (a
  // bound against a hang, not a timing the test relies on).
  bool WaitArrived(int n, std::chrono::seconds limit = std::chrono::seconds(120)) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, limit, [&] { return arrived_ >= n; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int arrived_ = 0;
  bool open_ = false;
};

// Opens the gate when the scope ends, so that a failed assertion does not leave a server thread
// held (the server's shutdown would wait for it).
class OpenOnExit {
 public:
  explicit OpenOnExit(Gate& gate) : gate_(gate) {}
  ~OpenOnExit() { gate_.Open(); }
  OpenOnExit(const OpenOnExit&) = delete;
  OpenOnExit& operator=(const OpenOnExit&) = delete;

 private:
  Gate& gate_;
};

}  // namespace uwb::test
