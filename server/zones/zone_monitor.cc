#include "server/zones/zone_monitor.h"

#include <limits>
#include <utility>

#include "server/core/status_macros.h"
#include "server/util/log.h"
#include "server/util/rate_limiter.h"
#include "server/util/thread_name.h"

namespace uwb::zones {
namespace {

absl::StatusOr<std::vector<Zone>> ReadZones(storage::Store& store) {
  UWB_ASSIGN_OR_RETURN(std::vector<zones::ZoneRecord> stored, store.zones().ListZones());
  std::vector<Zone> zones;
  for (zones::ZoneRecord& z : stored) zones.push_back(std::move(z.zone));
  return zones;
}

Fix FromPosition(const PositionFix& f) {
  return Fix{f.tag, f.time_ns, f.x_m, f.y_m, f.z_m, f.quality == "good"};
}

}  // namespace

ZoneMonitor::ZoneMonitor(storage::Store& store, live::PositionTracker& tracker,
                         ZoneMonitorOptions options)
    : store_(store), tracker_(tracker), options_(options), occupancy_(options.hysteresis) {}

absl::StatusOr<std::unique_ptr<ZoneMonitor>> ZoneMonitor::Start(storage::Store& store,
                                                                live::PositionTracker& tracker,
                                                                ZoneMonitorOptions options) {
  UWB_RETURN_IF_ERROR(ValidateHysteresis(options.hysteresis));
  std::unique_ptr<ZoneMonitor> m(new ZoneMonitor(store, tracker, options));
  absl::StatusOr<std::vector<Zone>> zones = ReadZones(store);
  if (!zones.ok()) return zones.status();
  UWB_ASSIGN_OR_RETURN(std::vector<storage::ZoneOccupant> occupants, store.zones().ListOccupancy());
  m->occupancy_.SetZones(std::move(*zones));
  for (const storage::ZoneOccupant& o : occupants) m->occupancy_.RestoreInside(o.zone, o.tag);
  m->stats_.zones = static_cast<int64_t>(m->occupancy_.zones());
  m->stats_.states = static_cast<int64_t>(m->occupancy_.states());
  // From the tracker's next fix on: the fixes it still holds were solved before this start.
  m->fix_cursor_ = std::numeric_limits<uint64_t>::max();
  (void)tracker.WaitForFixes(&m->fix_cursor_, std::chrono::milliseconds(0));
  Log(LogLevel::kInfo, "zones.started",
      {{"zones", m->stats_.zones},
       {"occupants_restored", occupants.size()},
       {"margin_m", options.hysteresis.margin_m},
       {"min_dwell_ms", options.hysteresis.min_dwell_ns / 1'000'000}});
  m->thread_ = std::thread([raw = m.get()] {
    NameThisThread("uwb-zones");
    raw->Run();
  });
  return m;
}

ZoneMonitor::~ZoneMonitor() {
  Stop();
  if (thread_.joinable()) thread_.join();
}

void ZoneMonitor::Stop() {
  std::lock_guard lock(mu_);
  stopping_ = true;
  output_cv_.notify_all();
  stop_cv_.notify_all();
}

bool ZoneMonitor::stopped() const {
  std::lock_guard lock(mu_);
  return stopping_;
}

absl::Status ZoneMonitor::Reload() {
  absl::StatusOr<std::vector<Zone>> zones = ReadZones(store_);
  std::lock_guard lock(mu_);
  if (!zones.ok()) {
    ++stats_.reloads_failed;
    Log(LogLevel::kError, "zones.reload_failed",
        {{"error", std::string(zones.status().message())}});
    return zones.status();
  }
  pending_zones_ = std::move(*zones);
  return absl::OkStatus();
}

void ZoneMonitor::AddListener(Listener listener) {
  std::lock_guard lock(listeners_mu_);
  listeners_.push_back(std::move(listener));
}

int ZoneMonitor::AddFixListener(FixListener listener) {
  std::lock_guard lock(listeners_mu_);
  const int id = next_fix_listener_++;
  fix_listeners_[id] = std::move(listener);
  return id;
}

void ZoneMonitor::RemoveFixListener(int id) {
  std::lock_guard lock(listeners_mu_);  // waits for a call in progress
  fix_listeners_.erase(id);
}

ZoneMonitorStats ZoneMonitor::stats() const {
  std::lock_guard lock(mu_);
  return stats_;
}

std::vector<ZoneEvent> ZoneMonitor::WaitForEvents(uint64_t* cursor,
                                                  std::chrono::milliseconds timeout,
                                                  int64_t* skipped) {
  std::unique_lock lock(mu_);
  output_cv_.wait_for(lock, timeout, [&] { return stopping_ || published_count_ > *cursor; });
  const uint64_t oldest = published_count_ - published_.size();
  std::vector<ZoneEvent> out;
  const uint64_t from = std::max(*cursor, oldest);
  for (uint64_t k = from; k < published_count_; ++k) out.push_back(published_[k - oldest]);
  if (skipped != nullptr) {
    *skipped = *cursor < oldest ? static_cast<int64_t>(oldest - *cursor) : 0;
  }
  *cursor = published_count_;
  return out;
}

void ZoneMonitor::PublishLocked(const std::vector<ZoneEvent>& events) {
  for (const ZoneEvent& e : events) {
    published_.push_back(e);
    ++published_count_;
    if (published_.size() > options_.published_history) published_.pop_front();
  }
  stats_.events += static_cast<int64_t>(events.size());
  if (!events.empty()) output_cv_.notify_all();
}

void ZoneMonitor::Run() {
  LogRateLimiter skip_log(std::chrono::seconds(10));
  for (;;) {
    {
      std::lock_guard lock(mu_);
      if (stopping_) return;
    }
    const uint64_t before = fix_cursor_;
    std::vector<PositionFix> fixes = tracker_.WaitForFixes(&fix_cursor_, options_.poll);
    const int64_t skipped = static_cast<int64_t>(fix_cursor_ - before - fixes.size());
    if (fixes.empty() && skipped == 0 && tracker_.stopped()) {
      // The tracker returns at once now; wait for our own stop instead of spinning.
      std::unique_lock lock(mu_);
      stop_cv_.wait_for(lock, options_.poll, [this] { return stopping_; });
      continue;
    }
    std::optional<std::vector<Zone>> zones;
    {
      std::lock_guard lock(mu_);
      zones = std::exchange(pending_zones_, std::nullopt);
    }
    if (zones) occupancy_.SetZones(std::move(*zones));
    std::vector<ZoneEvent> events;
    int64_t not_good = 0;
    bool zoned_wanted = false;
    {
      std::lock_guard lock(listeners_mu_);
      zoned_wanted = !fix_listeners_.empty();
    }
    std::vector<ZonedFix> zoned;
    for (PositionFix& f : fixes) {
      const Fix fix = FromPosition(f);
      if (!fix.good) ++not_good;
      for (ZoneEvent& e : occupancy_.Observe(fix)) events.push_back(std::move(e));
      if (zoned_wanted) zoned.push_back({std::move(f), occupancy_.InsideOf(fix.tag)});
    }
    if (skipped > 0) {
      if (std::optional<int64_t> left_out = skip_log.Admit("skipped")) {
        Log(LogLevel::kWarning, "zones.fixes_skipped",
            {{"fixes", skipped},
             {"suppressed_before", *left_out},
             {"why", "the tracker's fix history overran the zone monitor"}});
      }
    }
    bool stored = true;
    if (!events.empty()) {
      if (absl::Status s = store_.zones().AppendEvents(events); !s.ok()) {
        stored = false;
        Log(LogLevel::kError, "zones.events_not_stored",
            {{"events", events.size()}, {"error", std::string(s.message())}});
      }
      for (const ZoneEvent& e : events) {
        Log(LogLevel::kDebug, "zones.event",
            {{"zone", e.zone}, {"tag", e.tag}, {"kind", EventKindName(e.kind)}, {"id", e.id}});
      }
    }
    // Listeners before the counts: once stats() shows a fix, every listener has had it and its
    // events.
    if (!events.empty()) {
      std::lock_guard lock(listeners_mu_);
      for (const ZoneEvent& e : events) {
        for (const Listener& listener : listeners_) listener(e);
      }
    }
    if (!zoned.empty()) {
      std::lock_guard lock(listeners_mu_);
      for (const auto& [id, listener] : fix_listeners_) listener(zoned);
    }
    {
      std::lock_guard lock(mu_);
      stats_.fixes += static_cast<int64_t>(fixes.size());
      stats_.fixes_not_good += not_good;
      stats_.fixes_skipped += skipped;
      if (!stored) stats_.events_not_stored += static_cast<int64_t>(events.size());
      stats_.zones = static_cast<int64_t>(occupancy_.zones());
      stats_.states = static_cast<int64_t>(occupancy_.states());
      // Under the same lock as the fix counts: stats() never shows a fix without its events.
      PublishLocked(events);
    }
  }
}

}  // namespace uwb::zones
