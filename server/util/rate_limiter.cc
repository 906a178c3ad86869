#include "server/util/rate_limiter.h"

namespace uwb {

LogRateLimiter::LogRateLimiter(std::chrono::nanoseconds interval, Clock now)
    : interval_(interval), now_(std::move(now)) {}

std::optional<int64_t> LogRateLimiter::Admit(const std::string& key) {
  const std::chrono::steady_clock::time_point now = now_();
  std::lock_guard<std::mutex> lock(mutex_);
  auto [it, first] = keys_.try_emplace(key);
  State& s = it->second;
  if (!first && now - s.last < interval_) {
    ++s.suppressed;
    return std::nullopt;
  }
  const int64_t suppressed = s.suppressed;
  s.last = now;
  s.suppressed = 0;
  return suppressed;
}

}  // namespace uwb
