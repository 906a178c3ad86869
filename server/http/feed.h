// The live push feed's fan-out: one reader thread takes every published fix from the position
// tracker, prints it as JSON once, and appends it to the bounded queue of each subscription that
// wants it. A subscription whose client reads too slowly loses its oldest items (counted, and
// told to the client as `skipped`); nothing here ever waits for a client, so feeds cannot slow
// ingest or the tracker. Topics follow the omlox hub: `location_updates` (TagPosition JSON) and
// `fence_events` (ZoneEvent JSON, from a second reader thread on the zone monitor). A
// subscription may want only some tags and only some zones: the events of those zones, or the
// fixes of tags inside one of them — those come from the zone monitor, with the zones it found
// the tag inside after evaluating that very fix. Thread-safe.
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
#include "server/zones/zone_monitor.h"

namespace uwb::http {

inline constexpr char kLocationUpdates[] = "location_updates";
inline constexpr char kFenceEvents[] = "fence_events";
// Every topic a client may subscribe to.
inline constexpr std::array<const char*, 2> kFeedTopics = {kLocationUpdates, kFenceEvents};

struct FeedOptions {
  int max_clients = 100;       // --http-max-feed-clients; each holds one HTTP worker thread
  size_t client_queue = 4096;  // items waiting per client before its oldest are skipped
  size_t max_batch = 256;      // items per message at most
  // A client's messages at most this often (unless max_batch is reached): at 10 k fixes/s the
  // tracker publishes a thousand times a second, and waking every client's thread for each
  // would cost more CPU than ingest. Adds at most this much to a fix's latency.
  std::chrono::milliseconds min_interval{20};
  std::chrono::milliseconds heartbeat{10'000};  // a comment line this often on an idle feed
};

struct FeedStats {
  int64_t clients = 0;              // open now
  int64_t subscriptions_total = 0;  // ever opened
  int64_t refused_total = 0;        // beyond max_clients
  int64_t items_published = 0;      // fixes and zone events taken by the hub
  int64_t items_sent = 0;           // handed to clients
  int64_t items_skipped = 0;        // dropped from full client queues
  int64_t reader_skipped = 0;       // fixes or events the readers missed (history overrun)
  int64_t queued_items = 0;         // waiting in client queues now
};

// One JSON item and what a subscription's filters match: its tag, and its zones (a zone event's
// zone; the zones a fix's tag is inside, for fixes from the zone monitor).
struct FeedItem {
  std::string tag;
  std::vector<std::string> zones;
  std::shared_ptr<const std::string> json;
};

// What a subscription wants; an empty set does not filter.
struct FeedFilter {
  std::set<std::string> tags;
  std::set<std::string> zones;
  bool Wants(const FeedItem& item) const;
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
    // Where its items come from: fixes from the tracker, fixes from the zone monitor (a
    // location_updates feed filtered by zone), or zone events.
    enum class Source { kTrackerFixes, kZonedFixes, kZoneEvents };
    Source source() const { return source_; }
    // Items queued now, or the next ones within `timeout` (empty after the timeout).
    Batch Wait(std::chrono::milliseconds timeout);

   private:
    friend class FeedHub;
    Subscription(int64_t id, std::string topic, Source source, FeedFilter filter,
                 const FeedOptions& o)
        : id_(id),
          topic_(std::move(topic)),
          source_(source),
          filter_(std::move(filter)),
          options_(o) {}
    // Appends the wanted items; returns how many older items were dropped to make room.
    int64_t Push(const std::vector<FeedItem>& items, int64_t* accepted);
    void Stop();

    const int64_t id_;
    const std::string topic_;
    const Source source_;
    const FeedFilter filter_;
    const FeedOptions& options_;
    std::mutex mu_;
    std::condition_variable cv_;
    std::deque<std::shared_ptr<const std::string>> queue_;
    int64_t skipped_ = 0;
    std::chrono::steady_clock::time_point last_batch_{};  // when Wait last returned items
    bool stopped_ = false;
  };

  // `zones` (optional) feeds fence_events and the zone filter; both must outlive Stop().
  FeedHub(live::PositionTracker& tracker, zones::ZoneMonitor* zones, FeedOptions options);
  ~FeedHub();

  // INVALID_ARGUMENT for an unknown topic, or zones wanted of a hub without a zone monitor;
  // RESOURCE_EXHAUSTED beyond max_clients.
  absl::StatusOr<std::shared_ptr<Subscription>> Subscribe(const std::string& topic,
                                                          FeedFilter filter);
  void Unsubscribe(const Subscription& subscription);
  // Hands items from `source` to every subscription that wants them; never blocks on clients.
  void Publish(Subscription::Source source, const std::vector<FeedItem>& items);
  // Ends every subscription (their feeds close) and the reader threads. Idempotent.
  void Stop();
  FeedStats stats() const;
  const FeedOptions& options() const { return options_; }

 private:
  void ReadFixes();
  void ReadZoneEvents();
  void OnZonedFixes(const std::vector<zones::ZonedFix>& fixes);
  bool AnyoneWants(Subscription::Source source) const;  // needs mu_

  live::PositionTracker& tracker_;
  zones::ZoneMonitor* const zones_;
  int fix_listener_ = 0;  // on zones_, while the hub runs
  const FeedOptions options_;
  mutable std::mutex mu_;
  std::condition_variable stop_cv_;
  std::map<int64_t, std::shared_ptr<Subscription>> subscriptions_;
  int64_t next_id_ = 1;
  bool stopping_ = false;
  FeedStats stats_;  // except clients and queued_items, computed in stats()
  std::thread reader_, zone_reader_;
};

}  // namespace uwb::http
