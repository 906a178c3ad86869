// The publisher's bounded outbox between the tracker and the broker connection. Locations are
// "latest wins": one message per key (a tag); a newer one replaces the queued one in place and
// the replaced one is counted. Events (zone events) are never coalesced. When full, the oldest
// location is dropped first, an event only when nothing but events is queued; every drop is
// counted. Pop returns messages in the order their keys were first queued. Not thread-safe:
// the publisher guards it with its mutex.
#pragma once

#include <cstdint>
#include <deque>
#include <list>
#include <optional>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "storage/positions.h"

namespace uwb::mqtt {

struct OutboxMessage {
  std::string topic;
  std::string payload;
  int qos = 0;
  bool retain = false;
  std::string key;  // latest-wins key ("" for events)
  // A location whose payload is built only when it is sent: most fixes of a burst are
  // replaced before that, and their JSON would be wasted work on the watcher's thread.
  std::optional<storage::PositionFix> fix;
};

struct OutboxStats {
  int64_t latest_queued = 0;
  int64_t latest_overwritten = 0;  // replaced by a newer message of the same key
  int64_t latest_dropped = 0;      // dropped as the oldest when full
  int64_t events_queued = 0;
  int64_t events_dropped = 0;  // dropped when full of events
};

class Outbox {
 public:
  explicit Outbox(size_t capacity);  // at least 1

  // Latest-wins message under `message.key` (non-empty).
  void PutLatest(OutboxMessage message);
  // Queues an event; false when it pushed out the oldest event (counted).
  bool PutEvent(OutboxMessage message);
  // Puts back a message that could not be sent, ahead of everything, unless a newer message of
  // its key is queued. Not counted as queued again.
  void PutBack(OutboxMessage message);
  std::optional<OutboxMessage> Pop();

  size_t size() const { return latest_.size() + events_.size(); }
  bool empty() const { return size() == 0; }
  const OutboxStats& stats() const { return stats_; }

 private:
  struct Entry {
    int64_t seq;
    OutboxMessage message;
  };
  void MakeRoom();

  const size_t capacity_;
  int64_t next_seq_ = 1;
  int64_t front_seq_ = 0;  // PutBack goes before every seq handed out: counts down
  std::list<Entry> latest_;
  absl::flat_hash_map<std::string, std::list<Entry>::iterator> by_key_;
  std::deque<Entry> events_;
  OutboxStats stats_;
};

}  // namespace uwb::mqtt
