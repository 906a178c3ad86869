#include "server/mqtt/outbox.h"

#include <algorithm>

namespace uwb::mqtt {

Outbox::Outbox(size_t capacity) : capacity_(std::max<size_t>(capacity, 1)) {}

void Outbox::Forget(int64_t seq, const std::string& key) {
  if (key.empty()) {
    --events_queued_now_;
  } else if (auto newest = newest_by_key_.find(key);
             newest != newest_by_key_.end() && newest->second == seq) {
    newest_by_key_.erase(newest);
  }
}

void Outbox::Erase(std::map<int64_t, OutboxMessage>::iterator it) {
  Forget(it->first, it->second.key);
  messages_.erase(it);
}

void Outbox::MakeRoom() {
  while (size() >= capacity_) {
    bool dropped = false;
    while (!superseded_.empty() && !dropped) {
      const auto it = messages_.find(superseded_.front());
      superseded_.pop_front();
      if (it == messages_.end()) continue;  // sent meanwhile
      Erase(it);
      ++stats_.latest_overwritten;
      dropped = true;
    }
    if (dropped) continue;
    const auto oldest_location = std::find_if(messages_.begin(), messages_.end(),
                                              [](const auto& m) { return !m.second.key.empty(); });
    if (events_queued_now_ < messages_.size() && oldest_location != messages_.end()) {
      Erase(oldest_location);
      ++stats_.latest_dropped;
    } else {
      Erase(messages_.begin());
      ++stats_.events_dropped;
    }
  }
}

void Outbox::PutLatest(OutboxMessage message) {
  ++stats_.latest_queued;
  MakeRoom();
  const int64_t seq = next_seq_++;
  auto [newest, first] = newest_by_key_.try_emplace(message.key, seq);
  if (!first) {
    superseded_.push_back(newest->second);
    newest->second = seq;
  }
  messages_.emplace(seq, std::move(message));
}

bool Outbox::PutEvent(OutboxMessage message) {
  ++stats_.events_queued;
  const int64_t dropped_before = stats_.events_dropped;
  MakeRoom();
  ++events_queued_now_;
  messages_.emplace(next_seq_++, std::move(message));
  return stats_.events_dropped == dropped_before;
}

void Outbox::PutBack(OutboxMessage message) {
  const bool latest = !message.key.empty();
  if (latest && newest_by_key_.contains(message.key)) {
    ++stats_.latest_overwritten;  // a newer one is queued: this one is superseded
    return;
  }
  if (size() >= capacity_) {  // it is the oldest message: the one to drop
    ++(latest ? stats_.latest_dropped : stats_.events_dropped);
    return;
  }
  const int64_t seq = front_seq_--;
  if (latest) {
    newest_by_key_.emplace(message.key, seq);
  } else {
    ++events_queued_now_;
  }
  messages_.emplace(seq, std::move(message));
}

std::optional<OutboxMessage> Outbox::Pop() {
  if (empty()) return std::nullopt;
  auto it = messages_.begin();
  Forget(it->first, it->second.key);
  OutboxMessage out = std::move(it->second);
  messages_.erase(it);
  return out;
}

}  // namespace uwb::mqtt
