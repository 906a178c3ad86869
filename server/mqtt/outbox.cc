#include "server/mqtt/outbox.h"

#include <algorithm>

namespace uwb::mqtt {

Outbox::Outbox(size_t capacity) : capacity_(std::max<size_t>(capacity, 1)) {}

void Outbox::MakeRoom() {
  while (size() >= capacity_) {
    if (!latest_.empty()) {
      by_key_.erase(latest_.front().message.key);
      latest_.pop_front();
      ++stats_.latest_dropped;
    } else {
      events_.pop_front();
      ++stats_.events_dropped;
    }
  }
}

void Outbox::PutLatest(OutboxMessage message) {
  ++stats_.latest_queued;
  if (auto it = by_key_.find(message.key); it != by_key_.end()) {
    it->second->message = std::move(message);  // keeps its place: a busy tag cannot starve others
    ++stats_.latest_overwritten;
    return;
  }
  MakeRoom();
  std::string key = message.key;
  latest_.push_back({next_seq_++, std::move(message)});
  by_key_[key] = std::prev(latest_.end());
}

bool Outbox::PutEvent(OutboxMessage message) {
  ++stats_.events_queued;
  const int64_t dropped_before = stats_.events_dropped;
  MakeRoom();
  events_.push_back({next_seq_++, std::move(message)});
  return stats_.events_dropped == dropped_before;
}

void Outbox::PutBack(OutboxMessage message) {
  const bool latest = !message.key.empty();
  if (latest && by_key_.contains(message.key)) {
    ++stats_.latest_overwritten;  // a newer one is queued: this one is superseded
    return;
  }
  if (size() >= capacity_) {  // it is the oldest message: the one to drop
    ++(latest ? stats_.latest_dropped : stats_.events_dropped);
    return;
  }
  if (latest) {
    std::string key = message.key;
    latest_.push_front({front_seq_--, std::move(message)});
    by_key_[key] = latest_.begin();
  } else {
    events_.push_front({front_seq_--, std::move(message)});
  }
}

std::optional<OutboxMessage> Outbox::Pop() {
  if (empty()) return std::nullopt;
  const bool take_latest =
      events_.empty() || (!latest_.empty() && latest_.front().seq < events_.front().seq);
  OutboxMessage out;
  if (take_latest) {
    out = std::move(latest_.front().message);
    by_key_.erase(out.key);
    latest_.pop_front();
  } else {
    out = std::move(events_.front().message);
    events_.pop_front();
  }
  return out;
}

}  // namespace uwb::mqtt
