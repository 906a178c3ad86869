#include "server/live/position_tracker.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_join.h"
#include "server/core/antenna_delay.h"
#include "server/core/ds_twr.h"
#include "server/core/positioning/checked_fix.h"
#include "server/util/log.h"

namespace uwb::live {

// What a fix needs to know about the fleet, re-read every `refresh`.
struct PositionTracker::Context {
  std::map<std::string, Eigen::Vector3d> anchors;        // surveyed anchors
  std::map<std::string, double> calibrated_delay_ticks;  // active calibration, then registry
  std::optional<int64_t> calibration_id;
  positioning::Site site;                                     // the anchors' box and height span
  std::map<std::string, positioning::TagHeight> tag_heights;  // from registry metadata
  std::chrono::steady_clock::time_point loaded;

  // A device's total delay, and whether it is known (calibrated or programmed) or the default.
  std::pair<double, bool> Delay(const std::string& id) const {
    auto it = calibrated_delay_ticks.find(id);
    if (it != calibrated_delay_ticks.end()) return {it->second, true};
    return {kDefaultTotalDelayTicks, false};
  }
};

PositionTracker::PositionTracker(storage::Store& store, TrackerOptions options)
    : store_(store), options_(options), context_(std::make_unique<Context>()) {
  worker_ = std::thread([this] { Run(); });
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
  std::lock_guard lock(mu_);
  return stats_;
}

std::vector<storage::PositionFix> PositionTracker::WaitForFixes(uint64_t* cursor,
                                                                std::chrono::milliseconds timeout) {
  std::unique_lock lock(mu_);
  output_cv_.wait_for(lock, timeout, [&] { return stopping_ || published_count_ > *cursor; });
  const uint64_t oldest = published_count_ - published_.size();
  std::vector<storage::PositionFix> out;
  for (uint64_t k = std::max(*cursor, oldest); k < published_count_; ++k) {
    out.push_back(published_[k - oldest]);
  }
  *cursor = published_count_;
  return out;
}

void PositionTracker::Refresh() {
  auto next = std::make_unique<Context>();
  next->loaded = Now();
  if (auto devices = store_.fleet().ListDevices(); devices.ok()) {
    for (const storage::Device& d : *devices) {
      if (d.antenna_delay_ticks) next->calibrated_delay_ticks[d.id] = *d.antenna_delay_ticks;
      if (d.role == storage::DeviceRole::kAnchor && d.position) {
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
      for (const storage::DeviceDelayEstimate& d : result->delays) {
        next->calibrated_delay_ticks[d.device] = d.delay_ticks;  // overrides the registry
      }
    }
  }
  // Anchors all at (nearly) one height cannot resolve z: ModeFor solves in the plane instead.
  std::vector<Eigen::Vector3d> anchors;
  for (const auto& [id, p] : next->anchors) anchors.push_back(p);
  next->site = positioning::MakeSite(anchors);
  context_ = std::move(next);
}

void PositionTracker::Solve(const std::string& tag, Epoch& epoch,
                            std::vector<storage::PositionFix>& fixes) {
  std::vector<positioning::AnchorRange> ranges;
  for (const auto& [anchor, range] : epoch.range_m_by_anchor) {
    auto it = context_->anchors.find(anchor);  // it may have been deleted since the range
    if (it != context_->anchors.end()) ranges.push_back({anchor, it->second, range});
  }
  epoch.range_m_by_anchor.clear();
  positioning::CheckOptions check;
  check.enabled = options_.check_fixes;
  check.range_sigma_m = options_.range_sigma_m;
  check.site_margin_m = options_.site_margin_m;
  positioning::TagHeight height{options_.tag_height_m, options_.tag_height_sigma_m, false};
  if (auto it = context_->tag_heights.find(tag); it != context_->tag_heights.end()) {
    height = it->second;
  }
  positioning::FixOptions options = positioning::ModeFor(context_->site, height, check);
  // An uncalibrated tag's delay error is one offset on all its ranges: solve it when there is
  // an anchor to spare.
  const int coordinates = options.dimensions == positioning::Dimensions::k2D ? 2 : 3;
  options.estimate_range_bias =
      !context_->Delay(tag).second && static_cast<int>(ranges.size()) >= coordinates + 2;
  absl::StatusOr<positioning::CheckedFix> checked =
      positioning::SolveCheckedFix(ranges, context_->site, options, check);
  if (!checked.ok()) {
    std::lock_guard lock(mu_);
    ++stats_.epochs_skipped;
    return;
  }
  const positioning::Fix& fix = checked->fix;
  storage::PositionFix out;
  out.tag = tag;
  out.time_ns = epoch.start_ns;
  out.x_m = fix.position_m.x();
  out.y_m = fix.position_m.y();
  out.z_m = fix.position_m.z();
  out.anchors_used = fix.anchors_used;
  out.residual_rms_m = fix.residual_rms_m;
  out.dop = fix.dop;
  out.calibration_id = context_->calibration_id;
  // Published and stored whatever the quality: flagged, never silently good.
  out.quality = positioning::FixQualityName(checked->quality);
  out.excluded_anchors = checked->excluded_anchors;
  out.quality_reasons = absl::StrJoin(checked->reasons, "; ");
  auto finite_or_nan = [](double v) {
    return std::isfinite(v) ? v : std::numeric_limits<double>::quiet_NaN();
  };
  out.horizontal_sigma_m = finite_or_nan(fix.horizontal_sigma_m);
  out.vertical_sigma_m = finite_or_nan(fix.vertical_sigma_m);
  {
    std::lock_guard lock(mu_);
    if (checked->quality != positioning::FixQuality::kGood) ++stats_.fixes_flagged;
    stats_.anchors_excluded += static_cast<int64_t>(checked->excluded_anchors.size());
  }
  fixes.push_back(std::move(out));
}

void PositionTracker::Take(const RangingSample& s, std::vector<storage::PositionFix>& fixes) {
  const bool initiator_anchor = context_->anchors.count(s.initiator) > 0;
  const bool responder_anchor = context_->anchors.count(s.responder) > 0;
  if (initiator_anchor == responder_anchor) return;  // anchor pairs calibrate, tag pairs nothing
  const std::string& tag = initiator_anchor ? s.responder : s.initiator;
  const std::string& anchor = initiator_anchor ? s.initiator : s.responder;
  const int64_t time_ns = s.time_ns.value_or(0);
  auto [it, added] = tags_.try_emplace(tag);
  TagState& state = it->second;
  state.last_update = ++updates_;
  state.last_seen = Now();
  Epoch& epoch = state.epoch;
  if (!epoch.range_m_by_anchor.empty() && time_ns - epoch.start_ns >= options_.epoch_ns) {
    Solve(tag, epoch, fixes);
  }
  if (epoch.range_m_by_anchor.empty()) epoch.start_ns = time_ns;
  const double pair_delay = context_->Delay(tag).first + context_->Delay(anchor).first;
  const double tof = DelayCorrectedAdsTofTicks(ComputeIntervals(s.timestamps), pair_delay);
  epoch.range_m_by_anchor[anchor] = TicksToMeters(tof, options_.speed_of_light_mps);
  if (added && tags_.size() > options_.max_tags) Evict(/*over_cap=*/true, fixes);
}

void PositionTracker::Evict(bool over_cap, std::vector<storage::PositionFix>& fixes) {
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
    // What an idle flush would have done with the open epoch; the fix is not lost.
    if (!it->second.epoch.range_m_by_anchor.empty()) Solve(it->first, it->second.epoch, fixes);
    tags_.erase(it);
  }
  std::lock_guard lock(mu_);
  stats_.tags_evicted += static_cast<int64_t>(victims.size());
}

void PositionTracker::Publish(std::vector<storage::PositionFix> fixes) {
  if (fixes.empty()) return;
  if (absl::Status s = store_.positions().Append(fixes); !s.ok()) {
    Log(LogLevel::kWarning, "positions.append_failed", {{"error", std::string(s.message())}});
  }
  std::lock_guard lock(mu_);
  stats_.fixes += static_cast<int64_t>(fixes.size());
  for (storage::PositionFix& f : fixes) {
    published_.push_back(std::move(f));
    ++published_count_;
    if (published_.size() > options_.published_history) published_.pop_front();
  }
  output_cv_.notify_all();
}

void PositionTracker::Run() {
  Refresh();
  while (true) {
    std::vector<RangingSample> batch;
    bool stopping = false, invalidated = false;
    {
      std::unique_lock lock(mu_);
      const bool got = input_cv_.wait_for(lock, options_.idle_flush,
                                          [&] { return stopping_ || !queue_.empty(); });
      stopping = stopping_;
      invalidated = std::exchange(invalidated_, false);
      if (got && !queue_.empty()) {
        batch = std::move(queue_.front());
        queue_.pop_front();
        queued_samples_ -= batch.size();
      }
    }
    std::vector<storage::PositionFix> fixes;
    if (invalidated || Now() - context_->loaded > options_.refresh) {
      Refresh();
      Evict(/*over_cap=*/false, fixes);
    }
    for (const RangingSample& s : batch) Take(s, fixes);
    if (batch.empty()) {  // idle (or stopping): solve the epochs left open
      for (auto& [tag, state] : tags_) {
        if (!state.epoch.range_m_by_anchor.empty()) Solve(tag, state.epoch, fixes);
      }
    }
    {
      std::lock_guard lock(mu_);
      stats_.tags = static_cast<int64_t>(tags_.size());
    }
    Publish(std::move(fixes));
    if (stopping && batch.empty()) return;
  }
}

}  // namespace uwb::live
