#include "server/live/fix_writer.h"

#include <string>
#include <utility>

#include "server/util/log.h"
#include "server/util/rate_limiter.h"
#include "server/util/thread_name.h"

namespace uwb::live {

FixWriter::FixWriter(storage::Store& store, size_t capacity, size_t max_batch)
    : store_(store), capacity_(capacity), max_batch_(max_batch) {
  worker_ = std::thread([this] {
    NameThisThread("uwb-fix-writer");
    Run();
  });
}

FixWriter::~FixWriter() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
    cv_.notify_all();
  }
  worker_.join();
}

void FixWriter::Write(std::vector<PositionFix> fixes) {
  if (fixes.empty()) return;
  std::lock_guard lock(mu_);
  for (PositionFix& f : fixes) {
    if (queue_.size() >= capacity_) {
      ++stats_.dropped;
      continue;
    }
    queue_.push_back(std::move(f));
    ++accepted_;
  }
  cv_.notify_one();
}

void FixWriter::Flush() {
  std::unique_lock lock(mu_);
  const uint64_t target = accepted_;
  done_cv_.wait(lock, [&] { return written_ >= target; });
}

FixWriterStats FixWriter::stats() const {
  std::lock_guard lock(mu_);
  FixWriterStats s = stats_;
  s.queued = static_cast<int64_t>(queue_.size());
  return s;
}

void FixWriter::Run() {
  while (true) {
    std::vector<PositionFix> batch;
    {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping, everything stored
      const size_t n = std::min(queue_.size(), max_batch_);
      batch.assign(std::make_move_iterator(queue_.begin()),
                   std::make_move_iterator(queue_.begin() + static_cast<std::ptrdiff_t>(n)));
      queue_.erase(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(n));
    }
    const absl::Status s = store_.positions().Append(batch);
    if (!s.ok()) {
      if (std::optional<int64_t> left_out = failures_logged_.Admit("append")) {
        Log(LogLevel::kWarning, "positions.append_failed",
            {{"fixes", batch.size()},
             {"error", std::string(s.message())},
             {"suppressed_before", *left_out}});
      }
    }
    std::lock_guard lock(mu_);
    (s.ok() ? stats_.stored : stats_.failed) += static_cast<int64_t>(batch.size());
    written_ += batch.size();
    done_cv_.notify_all();
  }
}

}  // namespace uwb::live
