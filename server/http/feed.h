// The live push feed's fan-out: one reader thread takes every published fix from the position
// tracker, prints it as JSON once, and appends the batch to a bounded history shared by every
// subscription of that source; each subscription is only a cursor into it. Publishing costs the
// same for one client as for a hundred, and a client's thread copies the bytes it sends and
// nothing else. A client that reads too slowly falls off the history's end and loses its oldest
// unread items (counted, and told to the client as `skipped`); nothing here ever waits for a
// client, so feeds cannot slow ingest or the tracker. Topics follow the omlox hub:
// `location_updates` (TagPosition JSON) and `fence_events` (ZoneEvent JSON, from a second reader
// thread on the zone monitor). A subscription may want only some tags and only some zones: the
// events of those zones, or the fixes of tags inside one of them — those come from the zone
// monitor, with the zones it found the tag inside after evaluating that very fix. Thread-safe.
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
  int max_clients = 100;  // --http-max-feed-clients; each holds one HTTP worker thread
  // Items of each source kept for its clients: one further behind skips its oldest unread.
  size_t client_queue = 4096;
  size_t max_batch = 256;  // items per SSE message at most (one write may hold several)
  // A client's thread wakes at most this often: at 10 k fixes/s the tracker publishes a thousand
  // times a second, and waking every client for each would cost more CPU than ingest. Adds at
  // most this much to a fix's latency.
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
  int64_t queued_items = 0;         // published but not yet read, summed over clients (filtered
                                    // ones count what their filter may drop)
};

// One JSON item and what a subscription's filters match: its tag, and its zones (a zone event's
// zone; the zones a fix's tag is inside, for fixes from the zone monitor).
struct FeedItem {
  std::string tag;
  std::vector<std::string> zones;
  std::string json;
};

// What a subscription wants; an empty set does not filter.
struct FeedFilter {
  std::set<std::string> tags;
  std::set<std::string> zones;
  bool Wants(const FeedItem& item) const;
};

// Appends `items` to `out` as SSE `message` events of at most `max_batch` (>= 1) items each:
// `event: message`, then `data: ` + `envelope` + `,"payload":[` + the items + `]}`.
void AppendSseMessages(const std::string& envelope, const std::vector<const std::string*>& items,
                       size_t max_batch, std::string& out);

class FeedHub {
 public:
  // One Publish call's items, shared by every subscription that reads them.
  struct Block {
    uint64_t first = 0;  // sequence number of items[0] in its source
    std::vector<FeedItem> items;
    uint64_t end() const { return first + items.size(); }
  };

  class Subscription {
   public:
    struct Batch {
      std::vector<const std::string*> items;  // the JSON of each item, into `blocks`
      std::vector<std::shared_ptr<const Block>> blocks;
      int64_t skipped = 0;   // items lost since the previous batch
      bool stopped = false;  // the hub stops: end the feed
    };
    int64_t id() const { return id_; }
    const std::string& topic() const { return topic_; }
    // Where its items come from: fixes from the tracker, fixes from the zone monitor (a
    // location_updates feed filtered by zone), or zone events.
    enum class Source { kTrackerFixes, kZonedFixes, kZoneEvents };
    Source source() const { return source_; }
    // Every item published since the previous call, or the next ones within `timeout` (empty
    // after the timeout); at most one non-empty batch per min_interval.
    Batch Wait(std::chrono::milliseconds timeout);

   private:
    friend class FeedHub;
    Subscription(FeedHub& hub, int64_t id, std::string topic, Source source, FeedFilter filter,
                 uint64_t cursor)
        : hub_(hub),
          id_(id),
          topic_(std::move(topic)),
          source_(source),
          filter_(std::move(filter)),
          cursor_(cursor) {}

    FeedHub& hub_;
    const int64_t id_;
    const std::string topic_;
    const Source source_;
    const FeedFilter filter_;
    // Guarded by hub_.mu_:
    uint64_t cursor_;      // the next item of the source's history to read
    int64_t skipped_ = 0;  // wanted items that left the history unread
    std::chrono::steady_clock::time_point last_batch_{};  // when Wait last returned items
  };

  // `zones` (optional) feeds fence_events and the zone filter; both must outlive Stop().
  FeedHub(live::PositionTracker& tracker, zones::ZoneMonitor* zones, FeedOptions options);
  ~FeedHub();

  // INVALID_ARGUMENT for an unknown topic, or zones wanted of a hub without a zone monitor;
  // RESOURCE_EXHAUSTED beyond max_clients.
  absl::StatusOr<std::shared_ptr<Subscription>> Subscribe(const std::string& topic,
                                                          FeedFilter filter);
  void Unsubscribe(const Subscription& subscription);
  // Appends items to the history of `source` and wakes its waiting clients; never blocks on
  // clients.
  void Publish(Subscription::Source source, std::vector<FeedItem> items);
  // Ends every subscription (their feeds close) and the reader threads. Idempotent.
  void Stop();
  FeedStats stats() const;
  const FeedOptions& options() const { return options_; }

 private:
  // A source's recent items, oldest first, and who waits for the next.
  struct History {
    std::deque<std::shared_ptr<const Block>> blocks;
    uint64_t end = 0;  // sequence number of the next item published
    size_t items = 0;  // in blocks
    std::condition_variable published;
  };

  void ReadFixes();
  void ReadZoneEvents();
  void OnZonedFixes(const std::vector<zones::ZonedFix>& fixes);
  bool AnyoneWants(Subscription::Source source) const;  // needs mu_
  History& HistoryOf(Subscription::Source source) { return histories_[static_cast<int>(source)]; }
  // Drops the oldest blocks beyond client_queue items, counting what each client loses.
  void Trim(Subscription::Source source);  // needs mu_

  live::PositionTracker& tracker_;
  zones::ZoneMonitor* const zones_;
  int fix_listener_ = 0;  // on zones_, while the hub runs
  const FeedOptions options_;
  mutable std::mutex mu_;
  std::condition_variable stop_cv_;  // only Stop() notifies it
  std::array<History, 3> histories_;
  std::map<int64_t, std::shared_ptr<Subscription>> subscriptions_;
  int64_t next_id_ = 1;
  bool stopping_ = false;
  FeedStats stats_;  // except clients and queued_items, computed in stats()
  std::thread reader_, zone_reader_;
};

}  // namespace uwb::http
