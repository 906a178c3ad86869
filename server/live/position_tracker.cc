#include "server/live/position_tracker.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_join.h"
#include "server/core/antenna_delay.h"
#include "server/core/ds_twr.h"
#include "server/core/dw1000_time.h"
#include "server/core/positioning/epoch_fix.h"
#include "server/util/log.h"
#include "server/util/thread_name.h"

namespace uwb::live {

PositionTracker::TagState::TagState(int64_t window_ticks) : epochs(window_ticks) {}
PositionTracker::TagState::~TagState() = default;
PositionTracker::TagState::TagState(TagState&&) noexcept = default;

// The fleet as fixes see it, and when it was read (re-read every `refresh`).
struct PositionTracker::Context : positioning::FleetGeometry {
  std::chrono::steady_clock::time_point loaded;
};

PositionTracker::PositionTracker(storage::Store& store, TrackerOptions options)
    : store_(store),
      options_(options),
      window_ticks_(
          static_cast<int64_t>(SecondsToTicks(static_cast<double>(options.epoch_ns) * 1e-9))),
      writer_(store, options.store_queue_capacity, options.store_batch),
      context_(std::make_unique<Context>()) {
  worker_ = std::thread([this] {
    NameThisThread("uwb-tracker");
    Run();
  });
}

PositionTracker::~PositionTracker() {
  Stop();
  worker_.join();
}

void PositionTracker::Stop() {
  std::lock_guard lock(mu_);
  stopping_ = true;
  input_cv_.notify_all();
  output_cv_.notify_all();
}

void PositionTracker::Invalidate() {
  std::lock_guard lock(mu_);
  invalidated_ = true;
}

bool PositionTracker::stopped() const {
  std::lock_guard lock(mu_);
  return stopping_;
}

void PositionTracker::Offer(std::vector<RangingSample> samples) {
  std::lock_guard lock(mu_);
  stats_.samples_offered += static_cast<int64_t>(samples.size());
  if (stopping_ || queued_samples_ + samples.size() > options_.queue_capacity) {
    stats_.samples_dropped += static_cast<int64_t>(samples.size());
    return;
  }
  queued_samples_ += samples.size();
  queue_.push_back(std::move(samples));
  input_cv_.notify_one();
}

std::chrono::steady_clock::time_point PositionTracker::Now() const {
  return options_.now ? options_.now() : std::chrono::steady_clock::now();
}

TrackerStats PositionTracker::stats() const {
  const FixWriterStats written = writer_.stats();
  std::lock_guard lock(mu_);
  TrackerStats s = stats_;
  s.fixes_stored = written.stored;
  s.fixes_not_stored = written.dropped + written.failed;
  return s;
}

void PositionTracker::FlushStore() { writer_.Flush(); }

std::vector<PositionFix> PositionTracker::WaitForFixes(uint64_t* cursor,
                                                       std::chrono::milliseconds timeout) {
  return WaitForFixes(cursor, timeout, nullptr);
}

std::vector<PositionFix> PositionTracker::WaitForFixes(uint64_t* cursor,
                                                       std::chrono::milliseconds timeout,
                                                       uint64_t* skipped) {
  std::unique_lock lock(mu_);
  output_cv_.wait_for(lock, timeout, [&] { return stopping_ || published_count_ > *cursor; });
  const uint64_t oldest = published_count_ - published_.size();
  // Cursor 0 asks for the oldest kept; any other cursor before it fell behind.
  const uint64_t missed = *cursor != 0 && *cursor < oldest ? oldest - *cursor : 0;
  stats_.watcher_fixes_skipped += static_cast<int64_t>(missed);
  if (skipped != nullptr) *skipped = missed;
  std::vector<PositionFix> out;
  const uint64_t from = std::max(*cursor, oldest);
  if (from < published_count_) out.reserve(published_count_ - from);
  for (uint64_t k = from; k < published_count_; ++k) out.push_back(published_[k - oldest]);
  *cursor = published_count_;
  return out;
}

void PositionTracker::Refresh() {
  auto next = std::make_unique<Context>();
  next->loaded = Now();
  if (auto devices = store_.fleet().ListDevices(); devices.ok()) {
    for (const Device& d : *devices) {
      if (d.antenna_delay_ticks) next->calibrated_delay_ticks[d.id] = *d.antenna_delay_ticks;
      if (d.role == DeviceRole::kAnchor && d.position) {
        next->anchors[d.id] = {d.position->x_m, d.position->y_m, d.position->z_m};
      }
      auto height = d.metadata.find("tag_height_m");
      double h = 0, sigma = 0;
      if (height != d.metadata.end() && absl::SimpleAtod(height->second, &h) && std::isfinite(h)) {
        auto s = d.metadata.find("tag_height_sigma_m");
        if (s != d.metadata.end() && !(absl::SimpleAtod(s->second, &sigma) && sigma >= 0)) {
          sigma = 0;
        }
        next->tag_heights[d.id] = {h, std::isfinite(sigma) ? sigma : 0.0, true};
      }
    }
  }
  if (auto active = store_.calibrations().GetActive(); active.ok() && active->has_value()) {
    if (auto result = store_.calibrations().GetResult((*active)->job_id); result.ok()) {
      next->calibration_id = (*active)->job_id;
      for (const calibration::DeviceDelay& d : result->devices) {
        next->calibrated_delay_ticks[d.id] = d.delay_ticks;  // overrides the registry
      }
    }
  }
  // Anchors all at (nearly) one height cannot resolve z: ModeFor solves in the plane instead.
  std::vector<Eigen::Vector3d> anchors;
  for (const auto& [id, p] : next->anchors) anchors.push_back(p);
  next->site = positioning::MakeSite(anchors);
  context_ = std::move(next);
}

void PositionTracker::Solve(const std::string& tag, const positioning::ClosedEpoch& epoch,
                            std::vector<PositionFix>& fixes) {
  if (epoch.why == positioning::ClosedEpoch::Why::kComplete) ++local_.epochs_complete;
  if (epoch.why == positioning::ClosedEpoch::Why::kDeadline) ++local_.epochs_deadline;
  positioning::EpochFixOptions options;
  options.check.enabled = options_.check_fixes;
  options.check.range_sigma_m = options_.range_sigma_m;
  options.check.site_margin_m = options_.site_margin_m;
  options.default_height = {options_.tag_height_m, options_.tag_height_sigma_m, false};
  options.range_sigma_m = options_.range_sigma_m;
  positioning::TagTrack* track = nullptr;
  if (options_.tracking_filter) {
    if (auto it = tags_.find(tag); it != tags_.end()) track = &it->second.track;
  }
  positioning::EpochFix solved =
      positioning::SolveEpoch(tag, epoch.unix_ns, epoch.ranges_m, *context_, options, track);
  if (!solved.fix) {
    ++local_.epochs_skipped;
    return;
  }
  if (solved.flagged) ++local_.fixes_flagged;
  local_.anchors_excluded += solved.anchors_excluded;
  fixes.push_back(*std::move(solved.fix));
}

void PositionTracker::SolveClosed(const std::string& tag, std::vector<PositionFix>& fixes) {
  for (const positioning::ClosedEpoch& epoch : closed_) Solve(tag, epoch, fixes);
  closed_.clear();
}

void PositionTracker::Take(const RangingSample& s, std::chrono::steady_clock::time_point now,
                           const uint64_t* gateway_batches, std::vector<PositionFix>& fixes) {
  const bool initiator_anchor = context_->anchors.count(s.initiator) > 0;
  const bool responder_anchor = context_->anchors.count(s.responder) > 0;
  if (initiator_anchor == responder_anchor) return;  // anchor pairs calibrate, tag pairs nothing
  const std::string& tag = initiator_anchor ? s.responder : s.initiator;
  const std::string& anchor = initiator_anchor ? s.initiator : s.responder;
  auto [it, added] = tags_.try_emplace(tag, window_ticks_);
  TagState& state = it->second;
  state.last_update = ++updates_;
  state.last_seen = now;
  state.gateway_batches = gateway_batches;
  state.gateway_batch = *gateway_batches;
  const positioning::TagClock::Reading at = state.clock.Read(
      positioning::TagStampOf(s, /*tag_is_initiator=*/!initiator_anchor), s.time_ns.value_or(0));
  if (at.reset) {
    state.epochs.Close(positioning::ClosedEpoch::Why::kFlush, closed_);
    state.epochs.ForgetClosed();
    ++local_.clock_resets;
  }
  const double pair_delay = context_->Delay(tag).first + context_->Delay(anchor).first;
  const double tof = DelayCorrectedAdsTofTicks(ComputeIntervals(s.timestamps), pair_delay);
  const uint64_t open_before = state.epochs.open() ? state.epochs.open_id() : 0;
  if (!state.epochs.Add(anchor, TicksToMeters(tof, options_.speed_of_light_mps), at.ticks,
                        at.unix_ns, closed_)) {
    ++local_.samples_late;
  }
  if (state.epochs.open() && state.epochs.open_id() != open_before) {
    // The clock now, not the pass's `now`: a long pass must not shorten this epoch's wait.
    const auto arrived = Now();
    deadlines_.push_back({arrived + options_.epoch_deadline, arrived, tag, state.epochs.open_id()});
  }
  SolveClosed(tag, fixes);
  if (added && tags_.size() > options_.max_tags) Evict(/*over_cap=*/true, fixes);
}

void PositionTracker::ExpireDeadlines(std::chrono::steady_clock::time_point now,
                                      std::vector<PositionFix>& fixes) {
  while (!deadlines_.empty() && deadlines_.front().at <= now) {
    Deadline d = std::move(deadlines_.front());
    deadlines_.pop_front();
    auto it = tags_.find(d.tag);
    if (it == tags_.end() || !it->second.epochs.open() ||
        it->second.epochs.open_id() != d.epoch_id) {
      continue;  // solved meanwhile
    }
    const TagState& state = it->second;
    if (*state.gateway_batches == state.gateway_batch &&
        now - d.opened < 10 * options_.epoch_deadline) {
      d.at = now + options_.epoch_deadline;  // nothing newer from its gateway yet: wait on
      deadlines_.push_back(std::move(d));    // still in order: every other entry is due earlier
      continue;
    }
    it->second.epochs.Close(positioning::ClosedEpoch::Why::kDeadline, closed_);
    SolveClosed(it->first, fixes);
  }
}

void PositionTracker::Evict(bool over_cap, std::vector<PositionFix>& fixes) {
  std::vector<const std::string*> victims;
  if (over_cap) {
    // A tenth at once, so a stream of new ids costs one O(tags) pass per tenth, not per id.
    const size_t keep = options_.max_tags - options_.max_tags / 10;
    std::vector<std::pair<uint64_t, const std::string*>> by_age;
    by_age.reserve(tags_.size());
    for (const auto& [tag, state] : tags_) by_age.emplace_back(state.last_update, &tag);
    const size_t drop = by_age.size() - std::min(keep, by_age.size());
    std::nth_element(by_age.begin(), by_age.begin() + drop, by_age.end());
    for (size_t k = 0; k < drop; ++k) victims.push_back(by_age[k].second);
  } else {
    const auto cutoff = Now() - options_.tag_idle;
    for (const auto& [tag, state] : tags_) {
      if (state.last_seen < cutoff) victims.push_back(&tag);
    }
  }
  for (const std::string* tag : victims) {
    auto it = tags_.find(*tag);
    // What its deadline would have done with the open epoch; the fix is not lost.
    it->second.epochs.Close(positioning::ClosedEpoch::Why::kFlush, closed_);
    SolveClosed(it->first, fixes);
    tags_.erase(it);
  }
  local_.tags_evicted += static_cast<int64_t>(victims.size());
}

void PositionTracker::Publish(std::vector<PositionFix> fixes) {
  // The history's writer takes the fixes before they are counted, so that FlushStore after any
  // count stats() shows (fixes, passes) stores them all.
  writer_.Write(fixes);
  {
    std::lock_guard lock(mu_);
    // Counters of this pass; `tags`, `fixes_stored` and `fixes_not_stored` are not summed.
    TrackerStats& t = stats_;
    const TrackerStats& d = local_;
    t.samples_late += d.samples_late;
    t.clock_resets += d.clock_resets;
    t.epochs_complete += d.epochs_complete;
    t.epochs_deadline += d.epochs_deadline;
    t.epochs_skipped += d.epochs_skipped;
    t.fixes_flagged += d.fixes_flagged;
    t.anchors_excluded += d.anchors_excluded;
    t.tags_evicted += d.tags_evicted;
    t.passes += d.passes;
    t.tags = static_cast<int64_t>(tags_.size());
    t.fixes += static_cast<int64_t>(fixes.size());
    for (const PositionFix& f : fixes) {
      published_.push_back(f);
      ++published_count_;
      if (published_.size() > options_.published_history) published_.pop_front();
    }
    if (!fixes.empty()) output_cv_.notify_all();
  }
  local_ = TrackerStats();
}

void PositionTracker::MaybeLogStats(std::chrono::steady_clock::time_point now) {
  if (options_.stats_log_interval.count() <= 0 ||
      now - last_stats_log_ < options_.stats_log_interval) {
    return;
  }
  last_stats_log_ = now;
  const TrackerStats s = stats();
  if (s.samples_offered == logged_.samples_offered && s.fixes == logged_.fixes) return;
  const bool dropped = s.samples_dropped > logged_.samples_dropped ||
                       s.fixes_not_stored > logged_.fixes_not_stored ||
                       s.watcher_fixes_skipped > logged_.watcher_fixes_skipped;
  Log(dropped ? LogLevel::kWarning : LogLevel::kInfo, "positions.stats",
      {{"samples_offered", s.samples_offered},
       {"samples_dropped", s.samples_dropped},
       {"samples_late", s.samples_late},
       {"fixes", s.fixes},
       {"fixes_stored", s.fixes_stored},
       {"fixes_not_stored", s.fixes_not_stored},
       {"watcher_fixes_skipped", s.watcher_fixes_skipped},
       {"epochs_complete", s.epochs_complete},
       {"epochs_deadline", s.epochs_deadline},
       {"epochs_skipped", s.epochs_skipped},
       {"fixes_flagged", s.fixes_flagged},
       {"clock_resets", s.clock_resets},
       {"tags", s.tags}});
  logged_ = s;
}

void PositionTracker::Run() {
  using SteadyClock = std::chrono::steady_clock;
  Refresh();
  last_stats_log_ = Now();
  while (true) {
    std::deque<std::vector<RangingSample>> batches;
    bool stopping = false, invalidated = false;
    {
      std::unique_lock lock(mu_);
      auto ready = [&] { return stopping_ || !queue_.empty(); };
      SteadyClock::duration wait = options_.refresh;
      if (!deadlines_.empty()) {
        wait = std::clamp(deadlines_.front().at - Now(), SteadyClock::duration(0), wait);
      }
      input_cv_.wait_for(lock, wait, ready);
      stopping = stopping_;
      invalidated = std::exchange(invalidated_, false);
      batches.swap(queue_);
      queued_samples_ = 0;
    }
    std::vector<PositionFix> fixes;
    const auto now = Now();
    if (invalidated || now - context_->loaded > options_.refresh) {
      Refresh();
      Evict(/*over_cap=*/false, fixes);
    }
    // Batch by batch, so the first batch's fixes reach watchers before the rest is solved.
    do {
      if (!batches.empty()) {
        const std::vector<RangingSample>& batch = batches.front();
        // One committed batch holds one gateway's samples.
        uint64_t* count = batch.empty() ? nullptr : &gateway_batches_[batch.front().gateway];
        if (count != nullptr) ++*count;
        for (const RangingSample& s : batch) Take(s, now, count, fixes);
        batches.pop_front();
      }
      ExpireDeadlines(Now(), fixes);
      if (batches.empty()) ++local_.passes;  // this pass is over once this Publish is
      if (stopping && batches.empty()) {     // solve the epochs left open
        for (auto& [tag, state] : tags_) {
          state.epochs.Close(positioning::ClosedEpoch::Why::kFlush, closed_);
          SolveClosed(tag, fixes);
        }
      }
      Publish(std::move(fixes));
      fixes.clear();
    } while (!batches.empty());
    MaybeLogStats(now);
    if (stopping) {
      std::lock_guard lock(mu_);
      if (queue_.empty()) break;
    }
  }
  writer_.Flush();
}

}  // namespace uwb::live
