#include "server/http/feed.h"

#include <algorithm>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/http/json.h"
#include "server/rpc/position_convert.h"
#include "server/rpc/zone_convert.h"
#include "server/util/log.h"

namespace uwb::http {

FeedHub::Subscription::Batch FeedHub::Subscription::Wait(std::chrono::milliseconds timeout) {
  std::unique_lock lock(mu_);
  cv_.wait_for(lock, timeout, [this] { return stopped_ || !queue_.empty(); });
  // Gather what comes within min_interval of the previous message into this one.
  cv_.wait_until(lock, last_batch_ + options_.min_interval,
                 [this] { return stopped_ || queue_.size() >= options_.max_batch; });
  Batch batch;
  batch.stopped = stopped_;
  const size_t n = std::min(queue_.size(), options_.max_batch);
  batch.items.assign(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(n));
  queue_.erase(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(n));
  batch.skipped = skipped_;
  skipped_ = 0;
  if (n > 0) last_batch_ = std::chrono::steady_clock::now();
  return batch;
}

int64_t FeedHub::Subscription::Push(const std::vector<FeedItem>& items, int64_t* accepted) {
  int64_t dropped = 0;
  bool wake = false;
  {
    std::lock_guard lock(mu_);
    const bool was_empty = queue_.empty();
    for (const FeedItem& item : items) {
      if (!filter_.Wants(item)) continue;
      if (queue_.size() >= options_.client_queue) {
        queue_.pop_front();  // the oldest goes: a live view wants the newest positions
        ++dropped;
      }
      queue_.push_back(item.json);
      ++*accepted;
    }
    skipped_ += dropped;
    // Wait() sleeps on an empty queue, then gathers until min_interval or a full batch: only
    // those two need a wake-up (one per push would cost a context switch per client).
    wake = (was_empty && !queue_.empty()) || queue_.size() >= options_.max_batch;
  }
  if (wake) cv_.notify_one();
  return dropped;
}

void FeedHub::Subscription::Stop() {
  {
    std::lock_guard lock(mu_);
    stopped_ = true;
  }
  cv_.notify_all();
}

bool FeedFilter::Wants(const FeedItem& item) const {
  if (!tags.empty() && !tags.count(item.tag)) return false;
  if (zones.empty()) return true;
  return std::any_of(item.zones.begin(), item.zones.end(),
                     [this](const std::string& z) { return zones.count(z) > 0; });
}

FeedHub::FeedHub(live::PositionTracker& tracker, zones::ZoneMonitor* zones, FeedOptions options)
    : tracker_(tracker), zones_(zones), options_(options), reader_([this] { ReadFixes(); }) {
  if (zones_ != nullptr) {
    zone_reader_ = std::thread([this] { ReadZoneEvents(); });
    fix_listener_ = zones_->AddFixListener(
        [this](const std::vector<zones::ZonedFix>& fixes) { OnZonedFixes(fixes); });
  }
}

FeedHub::~FeedHub() { Stop(); }

absl::StatusOr<std::shared_ptr<FeedHub::Subscription>> FeedHub::Subscribe(const std::string& topic,
                                                                          FeedFilter filter) {
  if (std::find_if(kFeedTopics.begin(), kFeedTopics.end(),
                   [&](const char* t) { return topic == t; }) == kFeedTopics.end()) {
    return absl::InvalidArgumentError(absl::StrCat("query parameter topic='", topic,
                                                   "' is not accepted; use one of ",
                                                   absl::StrJoin(kFeedTopics, ", ")));
  }
  using Source = Subscription::Source;
  const Source source = topic == kFenceEvents   ? Source::kZoneEvents
                        : !filter.zones.empty() ? Source::kZonedFixes
                                                : Source::kTrackerFixes;
  if (zones_ == nullptr && source != Source::kTrackerFixes) {  // a zone filter picks a zone source
    return absl::InvalidArgumentError(absl::StrCat(
        "topic '", topic, "' with zones needs the zone monitor, which this hub has not"));
  }
  std::lock_guard lock(mu_);
  if (stopping_) return absl::UnavailableError("the server is shutting down");
  if (static_cast<int>(subscriptions_.size()) >= options_.max_clients) {
    ++stats_.refused_total;
    return absl::ResourceExhaustedError(
        absl::StrCat("the push feed has its maximum of ", options_.max_clients,
                     " clients (--http-max-feed-clients); close one or raise the limit"));
  }
  const int64_t id = next_id_++;
  auto subscription = std::shared_ptr<Subscription>(
      new Subscription(id, topic, source, std::move(filter), options_));
  subscriptions_[id] = subscription;
  ++stats_.subscriptions_total;
  return subscription;
}

void FeedHub::Unsubscribe(const Subscription& subscription) {
  std::lock_guard lock(mu_);
  subscriptions_.erase(subscription.id());
}

void FeedHub::Publish(Subscription::Source source, const std::vector<FeedItem>& items) {
  std::lock_guard lock(mu_);
  stats_.items_published += static_cast<int64_t>(items.size());
  for (auto& [id, subscription] : subscriptions_) {
    if (subscription->source() != source) continue;
    int64_t accepted = 0;
    stats_.items_skipped += subscription->Push(items, &accepted);
    stats_.items_sent += accepted;
  }
}

void FeedHub::Stop() {
  if (fix_listener_ != 0) {  // first: after this no monitor call can reach the hub
    zones_->RemoveFixListener(fix_listener_);
    fix_listener_ = 0;
  }
  {
    std::lock_guard lock(mu_);
    if (stopping_ && !reader_.joinable()) return;
    stopping_ = true;
    for (auto& [id, subscription] : subscriptions_) subscription->Stop();
  }
  stop_cv_.notify_all();
  if (reader_.joinable()) reader_.join();
  if (zone_reader_.joinable()) zone_reader_.join();
}

bool FeedHub::AnyoneWants(Subscription::Source source) const {
  return std::any_of(subscriptions_.begin(), subscriptions_.end(),
                     [source](const auto& s) { return s.second->source() == source; });
}

void FeedHub::OnZonedFixes(const std::vector<zones::ZonedFix>& fixes) {
  {
    std::lock_guard lock(mu_);
    if (!AnyoneWants(Subscription::Source::kZonedFixes)) return;
  }
  std::vector<FeedItem> items;
  for (const zones::ZonedFix& z : fixes) {
    if (z.zones.empty()) continue;  // no zone filter wants a tag outside every zone
    v1::TagPosition p;
    rpc::PositionToProto(z.fix, &p);
    items.push_back({z.fix.tag, z.zones, std::make_shared<const std::string>(MessageJson(p))});
  }
  if (!items.empty()) Publish(Subscription::Source::kZonedFixes, items);
}

FeedStats FeedHub::stats() const {
  std::lock_guard lock(mu_);
  FeedStats s = stats_;
  s.clients = static_cast<int64_t>(subscriptions_.size());
  for (const auto& [id, subscription] : subscriptions_) {
    std::lock_guard sub_lock(subscription->mu_);
    s.queued_items += static_cast<int64_t>(subscription->queue_.size());
  }
  return s;
}

void FeedHub::ReadFixes() {
  uint64_t cursor = std::numeric_limits<uint64_t>::max();  // fixes from now on
  tracker_.WaitForFixes(&cursor, std::chrono::milliseconds(0));
  std::unique_lock lock(mu_);
  while (!stopping_) {
    if (tracker_.stopped()) {  // WaitForFixes no longer waits: idle until the hub stops
      stop_cv_.wait(lock, [this] { return stopping_; });
      break;
    }
    lock.unlock();
    const uint64_t before = cursor;
    std::vector<storage::PositionFix> fixes =
        tracker_.WaitForFixes(&cursor, std::chrono::milliseconds(100));
    const int64_t missed =
        static_cast<int64_t>(cursor - before) - static_cast<int64_t>(fixes.size());
    // Printed once for every client, and only when someone listens.
    bool anyone = false;
    {
      std::lock_guard check(mu_);
      anyone = AnyoneWants(Subscription::Source::kTrackerFixes);
      stats_.reader_skipped += missed;
    }
    std::vector<FeedItem> items;
    if (anyone) {
      items.reserve(fixes.size());
      for (const storage::PositionFix& f : fixes) {
        v1::TagPosition p;
        rpc::PositionToProto(f, &p);
        items.push_back({f.tag, {}, std::make_shared<const std::string>(MessageJson(p))});
      }
    }
    if (missed > 0) {
      Log(LogLevel::kWarning, "http.feed_reader_skipped",
          {{"fixes", missed}, {"why", "the feed reader fell behind the tracker's history"}});
    }
    if (!items.empty()) Publish(Subscription::Source::kTrackerFixes, items);
    lock.lock();
  }
}

// Zone events as the monitor publishes them (stored, id set), one JSON per event.
void FeedHub::ReadZoneEvents() {
  uint64_t cursor = std::numeric_limits<uint64_t>::max();  // events from now on
  zones_->WaitForEvents(&cursor, std::chrono::milliseconds(0));
  std::unique_lock lock(mu_);
  while (!stopping_) {
    if (zones_->stopped()) {  // WaitForEvents no longer waits: idle until the hub stops
      stop_cv_.wait(lock, [this] { return stopping_; });
      break;
    }
    lock.unlock();
    int64_t missed = 0;
    std::vector<zones::ZoneEvent> events =
        zones_->WaitForEvents(&cursor, std::chrono::milliseconds(100), &missed);
    std::vector<FeedItem> items;
    items.reserve(events.size());
    for (const zones::ZoneEvent& e : events) {
      v1::ZoneEvent proto;
      rpc::ZoneEventToProto(e, &proto);
      items.push_back({e.tag, {e.zone}, std::make_shared<const std::string>(MessageJson(proto))});
    }
    if (missed > 0) {
      Log(LogLevel::kWarning, "http.feed_reader_skipped",
          {{"zone_events", missed}, {"why", "the feed reader fell behind the zone monitor"}});
    }
    if (!items.empty()) Publish(Subscription::Source::kZoneEvents, items);
    lock.lock();
    stats_.reader_skipped += missed;
  }
}

}  // namespace uwb::http
