#include "server/mqtt/payloads.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_split.h"
#include "google/protobuf/util/time_util.h"
#include "server/core/printable.h"
#include "server/wire/position_convert.h"

namespace uwb::mqtt {
namespace {

using google::protobuf::util::TimeUtil;

// Accuracy radius (2DRMS) at which a good fix's quality reaches its floor.
constexpr double kZeroQualityRadiusM = 1.0;

double KnownOrZero(double v) { return std::isfinite(v) && v > 0 ? v : 0.0; }

v1::FixQuality QualityOf(const std::string& name) {
  if (name == "good") return v1::FIX_QUALITY_GOOD;
  if (name == "suspect") return v1::FIX_QUALITY_SUSPECT;
  if (name == "outside_site") return v1::FIX_QUALITY_OUTSIDE_SITE;
  return v1::FIX_QUALITY_UNSPECIFIED;
}

}  // namespace

int QualityPercent(v1::FixQuality quality, double accuracy_radius_m) {
  if (quality != v1::FIX_QUALITY_GOOD && quality != v1::FIX_QUALITY_SUSPECT) return 0;
  int score = 50;
  if (std::isfinite(accuracy_radius_m) && accuracy_radius_m > 0) {
    const double fraction = 1.0 - accuracy_radius_m / kZeroQualityRadiusM;
    score = std::clamp(static_cast<int>(std::lround(100 * fraction)), 1, 100);
  }
  return quality == v1::FIX_QUALITY_SUSPECT ? std::min(score, 50) : score;
}

v1::MqttTagLocation LocationMessage(const std::string& site, const PositionFix& fix) {
  v1::MqttTagLocation m;
  // Ids are checked where they enter; printed as text they must be UTF-8 whatever got through.
  m.set_site(Printable(site));
  m.set_tag_id(Printable(fix.tag));
  *m.mutable_time() = TimeUtil::NanosecondsToTimestamp(fix.time_ns);
  m.set_time_unix_ns(fix.time_ns);
  m.mutable_position()->set_x_m(fix.x_m);
  m.mutable_position()->set_y_m(fix.y_m);
  m.mutable_position()->set_z_m(fix.z_m);
  const v1::FixQuality quality = QualityOf(fix.quality);
  const double horizontal = KnownOrZero(fix.horizontal_sigma_m);
  m.set_fix_quality(quality);
  m.set_accuracy_radius_m(2 * horizontal);
  m.set_quality_percent(QualityPercent(quality, m.accuracy_radius_m()));
  m.set_horizontal_sigma_m(horizontal);
  m.set_vertical_sigma_m(KnownOrZero(fix.vertical_sigma_m));
  m.set_anchors_used(fix.anchors_used);
  for (const std::string& a : fix.excluded_anchors) m.add_excluded_anchor_ids(Printable(a));
  for (absl::string_view r : absl::StrSplit(fix.quality_reasons, "; ", absl::SkipEmpty())) {
    m.add_quality_reasons(Printable(std::string(r)));
  }
  m.set_residual_rms_m(KnownOrZero(fix.residual_rms_m));
  m.set_dop(KnownOrZero(fix.dop));
  m.set_calibration_job_id(fix.calibration_id.value_or(0));
  m.set_filtered(false);
  if (fix.tracked) wire::TrackedToProto(*fix.tracked, m.mutable_tracked());
  return m;
}

v1::MqttActiveCalibration CalibrationMessage(
    const std::string& site, const std::optional<storage::ActiveCalibration>& active,
    const calibration::CalibrationJob* job, int devices) {
  v1::MqttActiveCalibration m;
  m.set_site(Printable(site));
  if (!active.has_value()) return m;
  m.set_job_id(active->job_id);
  *m.mutable_activated_time() = TimeUtil::NanosecondsToTimestamp(active->activated_ns);
  m.set_activated_unix_ns(active->activated_ns);
  if (job != nullptr) {
    m.set_method(calibration::MethodName(job->method));
    if (job->verdict.level != calibration::VerdictLevel::kNotAssessed) {
      m.set_verdict(calibration::VerdictName(job->verdict.level));
    }
  }
  m.set_devices(devices);
  return m;
}

}  // namespace uwb::mqtt
