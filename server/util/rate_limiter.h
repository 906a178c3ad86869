// A rate limit for repetitive log lines (failed authentications from a misconfigured gateway, a
// scan): at most one line per key per interval, counting the lines left out so the next line
// can say how many there were. The clock is injected for tests. Thread-safe.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>

namespace uwb {

class LogRateLimiter {
 public:
  using Clock = std::function<std::chrono::steady_clock::time_point()>;

  explicit LogRateLimiter(
      std::chrono::nanoseconds interval,
      Clock now = [] { return std::chrono::steady_clock::now(); });

  // nullopt: leave this line out (it is counted). Otherwise write it, reporting the returned
  // number of lines of this key left out since the previous one.
  std::optional<int64_t> Admit(const std::string& key);

 private:
  struct State {
    std::chrono::steady_clock::time_point last;
    int64_t suppressed = 0;
  };

  const std::chrono::nanoseconds interval_;
  const Clock now_;
  std::mutex mutex_;
  std::map<std::string, State> keys_;  // few keys: one per failure reason
};

}  // namespace uwb
