#include "server/core/positioning/epoch_fix.h"

#include <cmath>
#include <limits>

#include "absl/strings/str_join.h"
#include "server/core/antenna_delay.h"
#include "server/core/positioning/tracking_filter.h"

namespace uwb::positioning {
namespace {

// The tracking filter's estimate at the epoch whose ranges gave `checked`. An uncalibrated
// tag's fix solves a common range offset: the filter, which has no such state, gets the ranges
// less the offset of the tag's last good fix. Nothing before the tag's track started.
std::optional<TrackedPosition> TrackedAt(TrackingFilter& filter, double& range_bias_m,
                                         int64_t time_ns, std::vector<AnchorRange> ranges,
                                         const FixOptions& mode, const CheckedFix& checked) {
  const bool good = checked.quality == FixQuality::kGood;
  if (good) range_bias_m = mode.estimate_range_bias ? checked.fix.range_bias_m : 0;
  for (AnchorRange& r : ranges) r.range_m -= range_bias_m;
  std::optional<TrackedFix> t = filter.Update(time_ns, ranges, mode, &checked);
  if (!t) return std::nullopt;
  // Never expected; but the store refuses a batch holding a non-finite estimate, and the fix
  // must not be lost with it: such an estimate is left out.
  if (!t->position_m.allFinite() || !t->velocity_mps.allFinite() ||
      !std::isfinite(t->horizontal_sigma_m) || !std::isfinite(t->vertical_sigma_m)) {
    return std::nullopt;
  }
  TrackedPosition out;
  out.x_m = t->position_m.x();
  out.y_m = t->position_m.y();
  out.z_m = t->position_m.z();
  out.vx_mps = t->velocity_mps.x();
  out.vy_mps = t->velocity_mps.y();
  out.vz_mps = t->velocity_mps.z();
  out.horizontal_sigma_m = t->horizontal_sigma_m;
  out.vertical_sigma_m = t->vertical_sigma_m;
  out.ranges_used = t->ranges_used;
  out.gated_anchors = std::move(t->gated_anchors);
  out.state = t->restarted ? TrackedPosition::State::kRestarted
              : t->refused ? TrackedPosition::State::kPredicted
                           : TrackedPosition::State::kUpdated;
  return out;
}

}  // namespace

TagTrack::TagTrack() = default;
TagTrack::~TagTrack() = default;
TagTrack::TagTrack(TagTrack&&) noexcept = default;
TagTrack& TagTrack::operator=(TagTrack&&) noexcept = default;

std::pair<double, bool> FleetGeometry::Delay(const std::string& id) const {
  auto it = calibrated_delay_ticks.find(id);
  if (it != calibrated_delay_ticks.end()) return {it->second, true};
  return {kDefaultTotalDelayTicks, false};
}

EpochFix SolveEpoch(const std::string& tag, int64_t time_ns,
                    const std::vector<std::pair<std::string, double>>& ranges_m,
                    const FleetGeometry& fleet, const EpochFixOptions& options, TagTrack* track) {
  EpochFix out;
  std::vector<AnchorRange> ranges;
  ranges.reserve(ranges_m.size());
  for (const auto& [anchor, range] : ranges_m) {
    auto it = fleet.anchors.find(anchor);  // it may have been deleted since the range
    if (it != fleet.anchors.end()) ranges.push_back({anchor, it->second, range});
  }
  TagHeight height = options.default_height;
  if (auto it = fleet.tag_heights.find(tag); it != fleet.tag_heights.end()) height = it->second;
  FixOptions mode = ModeFor(fleet.site, height, options.check);
  // An uncalibrated tag's delay error is one offset on all its ranges: solve it when there is
  // an anchor to spare.
  const int coordinates = mode.dimensions == Dimensions::k2D ? 2 : 3;
  mode.estimate_range_bias =
      !fleet.Delay(tag).second && static_cast<int>(ranges.size()) >= coordinates + 2;
  absl::StatusOr<CheckedFix> checked = SolveCheckedFix(ranges, fleet.site, mode, options.check);
  if (!checked.ok() || !checked->fix.position_m.allFinite()) return out;
  const Fix& fix = checked->fix;
  PositionFix p;
  p.tag = tag;
  p.time_ns = time_ns;
  p.x_m = fix.position_m.x();
  p.y_m = fix.position_m.y();
  p.z_m = fix.position_m.z();
  p.anchors_used = fix.anchors_used;
  p.residual_rms_m = fix.residual_rms_m;
  p.dop = fix.dop;
  p.calibration_id = fleet.calibration_id;
  // Published and stored whatever the quality: flagged, never silently good.
  p.quality = FixQualityName(checked->quality);
  p.excluded_anchors = checked->excluded_anchors;
  p.quality_reasons = absl::StrJoin(checked->reasons, "; ");
  auto finite_or_nan = [](double v) {
    return std::isfinite(v) ? v : std::numeric_limits<double>::quiet_NaN();
  };
  p.horizontal_sigma_m = finite_or_nan(fix.horizontal_sigma_m);
  p.vertical_sigma_m = finite_or_nan(fix.vertical_sigma_m);
  out.flagged = checked->quality != FixQuality::kGood;
  out.anchors_excluded = static_cast<int64_t>(checked->excluded_anchors.size());
  if (track != nullptr) {
    if (!track->filter) {
      TrackingOptions tracking;
      tracking.range_sigma_m = options.range_sigma_m;
      track->filter = std::make_unique<TrackingFilter>(tracking);
    }
    p.tracked = TrackedAt(*track->filter, track->range_bias_m, time_ns, ranges, mode, *checked);
  }
  out.fix = std::move(p);
  return out;
}

}  // namespace uwb::positioning
