#include "server/wire/position_convert.h"

#include <cmath>

#include "absl/strings/str_split.h"

namespace uwb::wire {

void PositionToProto(const PositionFix& f, v1::TagPosition* p) {
  p->set_tag_id(f.tag);
  p->set_time_ns(f.time_ns);
  p->mutable_position()->set_x_m(f.x_m);
  p->mutable_position()->set_y_m(f.y_m);
  p->mutable_position()->set_z_m(f.z_m);
  p->set_anchors_used(f.anchors_used);
  p->set_residual_rms_m(std::isnan(f.residual_rms_m) ? 0 : f.residual_rms_m);
  p->set_dop(std::isnan(f.dop) ? 0 : f.dop);
  p->set_calibration_job_id(f.calibration_id.value_or(0));
  if (f.quality == "good") {
    p->set_quality(v1::FIX_QUALITY_GOOD);
  } else if (f.quality == "suspect") {
    p->set_quality(v1::FIX_QUALITY_SUSPECT);
  } else if (f.quality == "outside_site") {
    p->set_quality(v1::FIX_QUALITY_OUTSIDE_SITE);
  }
  for (const std::string& a : f.excluded_anchors) p->add_excluded_anchor_ids(a);
  for (absl::string_view r : absl::StrSplit(f.quality_reasons, "; ", absl::SkipEmpty())) {
    p->add_quality_reasons(std::string(r));
  }
  p->set_horizontal_sigma_m(std::isfinite(f.horizontal_sigma_m) ? f.horizontal_sigma_m : 0);
  p->set_vertical_sigma_m(std::isfinite(f.vertical_sigma_m) ? f.vertical_sigma_m : 0);
  if (f.tracked) TrackedToProto(*f.tracked, p->mutable_tracked());
}

void TrackedToProto(const TrackedPosition& t, v1::TrackedPosition* p) {
  p->mutable_position()->set_x_m(t.x_m);
  p->mutable_position()->set_y_m(t.y_m);
  p->mutable_position()->set_z_m(t.z_m);
  p->set_vx_mps(t.vx_mps);
  p->set_vy_mps(t.vy_mps);
  p->set_vz_mps(t.vz_mps);
  p->set_horizontal_sigma_m(t.horizontal_sigma_m);
  p->set_vertical_sigma_m(t.vertical_sigma_m);
  p->set_ranges_used(t.ranges_used);
  for (const std::string& a : t.gated_anchors) p->add_gated_anchor_ids(a);
  switch (t.state) {
    case TrackedPosition::State::kUpdated:
      p->set_state(v1::TRACK_STATE_UPDATED);
      break;
    case TrackedPosition::State::kRestarted:
      p->set_state(v1::TRACK_STATE_RESTARTED);
      break;
    case TrackedPosition::State::kPredicted:
      p->set_state(v1::TRACK_STATE_PREDICTED);
      break;
  }
}

}  // namespace uwb::wire
