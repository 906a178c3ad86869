#include "server/http/feed.h"

#include <algorithm>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/http/json.h"
#include "server/util/log.h"
#include "server/util/thread_name.h"
#include "server/wire/position_convert.h"
#include "server/wire/zone_convert.h"

namespace uwb::http {

FeedHub::Subscription::Batch FeedHub::Subscription::Wait(std::chrono::milliseconds timeout) {
  std::unique_lock lock(hub_.mu_);
  // Sleep out the rest of min_interval since the last message (only Stop cuts it short): what
  // comes meanwhile goes in one batch.
  hub_.stop_cv_.wait_until(lock, last_batch_ + hub_.options_.min_interval,
                           [this] { return hub_.stopping_; });
  History& history = hub_.HistoryOf(source_);
  history.published.wait_for(lock, timeout,
                             [&] { return hub_.stopping_ || history.end > cursor_; });
  Batch batch;
  batch.stopped = hub_.stopping_;
  batch.skipped = std::exchange(skipped_, 0);
  // Trim moved every cursor it overtook, so the history holds all this one has not read.
  auto block = std::lower_bound(
      history.blocks.begin(), history.blocks.end(), cursor_,
      [](const std::shared_ptr<const Block>& b, uint64_t seq) { return b->end() <= seq; });
  for (; block != history.blocks.end(); ++block) {
    const Block& b = **block;
    bool any = false;
    for (size_t k = cursor_ > b.first ? cursor_ - b.first : 0; k < b.items.size(); ++k) {
      if (!filter_.Wants(b.items[k])) continue;
      batch.items.push_back(&b.items[k].json);
      any = true;
    }
    if (any) batch.blocks.push_back(*block);
  }
  cursor_ = history.end;
  hub_.stats_.items_sent += static_cast<int64_t>(batch.items.size());
  if (!batch.items.empty()) last_batch_ = std::chrono::steady_clock::now();
  return batch;
}

void AppendSseMessages(const std::string& envelope, const std::vector<const std::string*>& items,
                       size_t max_batch, std::string& out) {
  size_t bytes = 0;
  for (const std::string* item : items) bytes += item->size() + 1;
  const size_t messages = (items.size() + max_batch - 1) / max_batch;
  out.reserve(out.size() + bytes + messages * (envelope.size() + 40));
  for (size_t begin = 0; begin < items.size(); begin += max_batch) {
    absl::StrAppend(&out, "event: message\ndata: ", envelope, ",\"payload\":[");
    for (size_t k = begin; k < std::min(items.size(), begin + max_batch); ++k) {
      if (k > begin) out += ',';
      out += *items[k];
    }
    out += "]}\n\n";
  }
}

bool FeedFilter::Wants(const FeedItem& item) const {
  if (!tags.empty() && !tags.count(item.tag)) return false;
  if (zones.empty()) return true;
  return std::any_of(item.zones.begin(), item.zones.end(),
                     [this](const std::string& z) { return zones.count(z) > 0; });
}

FeedHub::FeedHub(live::PositionTracker& tracker, zones::ZoneMonitor* zones, FeedOptions options)
    : tracker_(tracker), zones_(zones), options_(options), reader_([this] {
        NameThisThread("uwb-feed-fixes");
        ReadFixes();
      }) {
  if (zones_ != nullptr) {
    zone_reader_ = std::thread([this] {
      NameThisThread("uwb-feed-zones");
      ReadZoneEvents();
    });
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
      new Subscription(*this, id, topic, source, std::move(filter), HistoryOf(source).end));
  subscriptions_[id] = subscription;
  ++stats_.subscriptions_total;
  return subscription;
}

void FeedHub::Unsubscribe(const Subscription& subscription) {
  std::lock_guard lock(mu_);
  subscriptions_.erase(subscription.id());
}

void FeedHub::Publish(Subscription::Source source, std::vector<FeedItem> items) {
  if (items.empty()) return;
  std::lock_guard lock(mu_);
  stats_.items_published += static_cast<int64_t>(items.size());
  History& history = HistoryOf(source);
  auto block = std::make_shared<Block>();
  block->first = history.end;
  block->items = std::move(items);
  history.end = block->end();
  history.items += block->items.size();
  history.blocks.push_back(std::move(block));
  Trim(source);
  history.published.notify_all();  // only clients that have read everything wait on it
}

void FeedHub::Trim(Subscription::Source source) {
  History& history = HistoryOf(source);
  while (!history.blocks.empty() &&
         history.items - history.blocks.front()->items.size() >= options_.client_queue) {
    const Block& oldest = *history.blocks.front();
    for (auto& [id, subscription] : subscriptions_) {
      Subscription& s = *subscription;
      if (s.source_ != source || s.cursor_ >= oldest.end()) continue;
      // The oldest unread go: a live view wants the newest positions.
      int64_t lost = 0;
      for (size_t k = s.cursor_ > oldest.first ? s.cursor_ - oldest.first : 0;
           k < oldest.items.size(); ++k) {
        lost += s.filter_.Wants(oldest.items[k]) ? 1 : 0;
      }
      s.skipped_ += lost;
      stats_.items_skipped += lost;
      s.cursor_ = oldest.end();
    }
    history.items -= oldest.items.size();
    history.blocks.pop_front();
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
  }
  stop_cv_.notify_all();
  for (History& history : histories_) history.published.notify_all();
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
    wire::PositionToProto(z.fix, &p);
    items.push_back({z.fix.tag, z.zones, MessageJson(p)});
  }
  Publish(Subscription::Source::kZonedFixes, std::move(items));
}

FeedStats FeedHub::stats() const {
  std::lock_guard lock(mu_);
  FeedStats s = stats_;
  s.clients = static_cast<int64_t>(subscriptions_.size());
  for (const auto& [id, subscription] : subscriptions_) {
    const History& history = histories_[static_cast<int>(subscription->source_)];
    s.queued_items += static_cast<int64_t>(history.end - subscription->cursor_);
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
    std::vector<PositionFix> fixes = tracker_.WaitForFixes(&cursor, std::chrono::milliseconds(100));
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
      for (const PositionFix& f : fixes) {
        v1::TagPosition p;
        wire::PositionToProto(f, &p);
        items.push_back({f.tag, {}, MessageJson(p)});
      }
    }
    if (missed > 0) {
      Log(LogLevel::kWarning, "http.feed_reader_skipped",
          {{"fixes", missed}, {"why", "the feed reader fell behind the tracker's history"}});
    }
    Publish(Subscription::Source::kTrackerFixes, std::move(items));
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
      wire::ZoneEventToProto(e, &proto);
      items.push_back({e.tag, {e.zone}, MessageJson(proto)});
    }
    if (missed > 0) {
      Log(LogLevel::kWarning, "http.feed_reader_skipped",
          {{"zone_events", missed}, {"why", "the feed reader fell behind the zone monitor"}});
    }
    Publish(Subscription::Source::kZoneEvents, std::move(items));
    lock.lock();
    stats_.reader_skipped += missed;
  }
}

}  // namespace uwb::http
