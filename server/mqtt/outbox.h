// The publisher's bounded outbox between the tracker and the broker connection. While there is
// room every message is kept, in the order queued, so a subscriber sees every fix of a tag.
// When full, a location goes first that a newer location of the same tag (its key) already
// supersedes — "latest wins" is how the queue sheds load, not what it does to every burst —
// then the oldest location, and an event only when nothing but events is queued. Every drop is
// counted. Not thread-safe: the publisher guards it with its mutex.
#pragma once

#include <cstdint>
#include <deque>
#include <map>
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
  // A location whose payload is built only when it is sent: one dropped under load costs no
  // JSON, and the watcher's thread does none.
  std::optional<PositionFix> fix;
};

struct OutboxStats {
  int64_t latest_queued = 0;
  int64_t latest_overwritten = 0;  // dropped when full: a newer message of its key was queued
  int64_t latest_dropped = 0;      // dropped when full as the oldest, none being superseded
  int64_t events_queued = 0;
  int64_t events_dropped = 0;  // dropped when full of events
};

class Outbox {
 public:
  explicit Outbox(size_t capacity);  // at least 1

  // A location under `message.key` (non-empty): it supersedes the key's queued ones.
  void PutLatest(OutboxMessage message);
  // Queues an event; false when it pushed out the oldest event (counted).
  bool PutEvent(OutboxMessage message);
  // Puts back a message that could not be sent, ahead of everything, unless a newer message of
  // its key is queued. Not counted as queued again.
  void PutBack(OutboxMessage message);
  std::optional<OutboxMessage> Pop();

  size_t size() const { return messages_.size(); }
  bool empty() const { return size() == 0; }
  const OutboxStats& stats() const { return stats_; }

 private:
  void MakeRoom();
  void Forget(int64_t seq, const std::string& key);  // the bookkeeping of a removed message
  void Erase(std::map<int64_t, OutboxMessage>::iterator it);

  const size_t capacity_;
  int64_t next_seq_ = 1;
  int64_t front_seq_ = 0;                      // PutBack goes before every seq handed out
  std::map<int64_t, OutboxMessage> messages_;  // by seq: the sending order
  // The newest queued seq of each key; its older queued seqs are superseded.
  absl::flat_hash_map<std::string, int64_t> newest_by_key_;
  // Seqs of superseded locations in the order they were superseded (some may be sent already:
  // skipped when met), the first to go when full.
  std::deque<int64_t> superseded_;
  size_t events_queued_now_ = 0;
  OutboxStats stats_;
};

}  // namespace uwb::mqtt
