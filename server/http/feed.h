// The live push feed's fan-out: one reader thread takes every published fix from the position
// tracker, prints it as JSON once, and appends it to the bounded queue of each subscription that
// wants it. A subscription whose client reads too slowly loses its oldest items (counted, and
// told to the client as `skipped`); nothing here ever waits for a client, so feeds cannot slow
// ingest or the tracker. Topics follow the omlox hub: `location_updates` now; another source
// (zones: `fence_events`) adds its topic to kFeedTopics and calls Publish. Thread-safe.
#pragma once

#include <array>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "server/live/position_tracker.h"

namespace uwb::http {

inline constexpr char kLocationUpdates[] = "location_updates";
// Every topic a client may subscribe to.
inline constexpr std::array<const char*, 1> kFeedTopics = {kLocationUpdates};

struct FeedOptions {
  int max_clients = 100;       // --http-max-feed-clients; each holds one HTTP worker thread
  size_t client_queue = 4096;  // items waiting per client before its oldest are skipped
  size_t max_batch = 256;      // items per message at most
  std::chrono::milliseconds heartbeat{10'000};  // a comment line this often on an idle feed
};

struct FeedStats {
  int64_t clients = 0;              // open now
  int64_t subscriptions_total = 0;  // ever opened
  int64_t refused_total = 0;        // beyond max_clients
  int64_t items_published = 0;      // fixes (or events) taken by the hub
  int64_t items_sent = 0;           // handed to clients
  int64_t items_skipped = 0;        // dropped from full client queues
  int64_t reader_skipped = 0;       // fixes the reader itself missed (tracker history overrun)
  int64_t queued_items = 0;         // waiting in client queues now
};

// One JSON item of a topic and the key a subscription's filter matches (the tag id).
struct FeedItem {
  std::string key;
  std::shared_ptr<const std::string> json;
};

class FeedHub {
 public:
  class Subscription {
   public:
    struct Batch {
      std::vector<std::shared_ptr<const std::string>> items;
      int64_t skipped = 0;   // items lost since the previous batch
      bool stopped = false;  // the hub stops: end the feed
    };
    int64_t id() const { return id_; }
    const std::string& topic() const { return topic_; }
    // Items queued now, or the next ones within `timeout` (empty after the timeout).
    Batch Wait(std::chrono::milliseconds timeout);

   private:
    friend class FeedHub;
    Subscription(int64_t id, std::string topic, std::set<std::string> keys, const FeedOptions& o)
        : id_(id), topic_(std::move(topic)), keys_(std::move(keys)), options_(o) {}
    // Appends the wanted items; returns how many older items were dropped to make room.
    int64_t Push(const std::vector<FeedItem>& items, int64_t* accepted);
    void Stop();

    const int64_t id_;
    const std::string topic_;
    const std::set<std::string> keys_;  // empty: every key
    const FeedOptions& options_;
    std::mutex mu_;
    std::condition_variable cv_;
    std::deque<std::shared_ptr<const std::string>> queue_;
    int64_t skipped_ = 0;
    bool stopped_ = false;
  };

  FeedHub(live::PositionTracker& tracker, FeedOptions options);
  ~FeedHub();

  // INVALID_ARGUMENT for an unknown topic; RESOURCE_EXHAUSTED beyond max_clients.
  absl::StatusOr<std::shared_ptr<Subscription>> Subscribe(const std::string& topic,
                                                          std::set<std::string> keys);
  void Unsubscribe(const Subscription& subscription);
  // Hands items of `topic` to every subscription that wants them; never blocks on clients.
  void Publish(const std::string& topic, const std::vector<FeedItem>& items);
  // Ends every subscription (their feeds close) and the reader thread. Idempotent.
  void Stop();
  FeedStats stats() const;
  const FeedOptions& options() const { return options_; }

 private:
  void ReadFixes();

  live::PositionTracker& tracker_;
  const FeedOptions options_;
  mutable std::mutex mu_;
  std::condition_variable stop_cv_;
  std::map<int64_t, std::shared_ptr<Subscription>> subscriptions_;
  int64_t next_id_ = 1;
  bool stopping_ = false;
  FeedStats stats_;  // except clients and queued_items, computed in stats()
  std::thread reader_;
};

}  // namespace uwb::http
