#include "server/core/positioning/tracking_filter.h"

#include <algorithm>
#include <cmath>

#include "Eigen/Dense"

namespace uwb::positioning {
namespace {

// z is not seen by a 2D site's ranges: hold it at the tag height this firmly.
constexpr double kPlaneHeightSigmaM = 0.01;

}  // namespace

void TrackingFilter::Start(int64_t time_ns, const Fix& raw, const FixOptions& mode) {
  started_ = true;
  time_ns_ = updated_ns_ = time_ns;
  refused_in_a_row_ = 0;
  x_.setZero();
  x_.head<3>() = raw.position_m;
  p_.setZero();
  const bool known = raw.covariance_m2.allFinite() && raw.covariance_m2.trace() > 0;
  p_.topLeftCorner<3, 3>() =
      known ? raw.covariance_m2 : Eigen::Matrix3d::Identity() * std::pow(0.1, 2);
  if (mode.dimensions == Dimensions::k2D) p_(2, 2) = std::pow(kPlaneHeightSigmaM, 2);
  // Nothing is known of the velocity yet but that it is below the speed gate.
  p_.bottomRightCorner<3, 3>() =
      Eigen::Matrix3d::Identity() * std::pow(options_.max_speed_mps / 3, 2);
}

void TrackingFilter::Predict(double dt_s) {
  if (dt_s <= 0) return;
  Matrix6 f = Matrix6::Identity();
  f.topRightCorner<3, 3>() = Eigen::Matrix3d::Identity() * dt_s;
  const double q = options_.accel_sigma_mps2 * options_.accel_sigma_mps2;
  Matrix6 noise = Matrix6::Zero();
  const Eigen::Matrix3d i3 = Eigen::Matrix3d::Identity();
  noise.topLeftCorner<3, 3>() = i3 * (q * dt_s * dt_s * dt_s / 3);
  noise.topRightCorner<3, 3>() = i3 * (q * dt_s * dt_s / 2);
  noise.bottomLeftCorner<3, 3>() = i3 * (q * dt_s * dt_s / 2);
  noise.bottomRightCorner<3, 3>() = i3 * (q * dt_s);
  x_ = f * x_;
  p_ = f * p_ * f.transpose() + noise;
}

TrackedFix TrackingFilter::Output() const {
  TrackedFix out;
  out.position_m = x_.head<3>();
  out.velocity_mps = x_.tail<3>();
  out.covariance_m2 = p_.topLeftCorner<3, 3>();
  out.horizontal_sigma_m = std::sqrt(std::max(0.0, p_(0, 0) + p_(1, 1)));
  out.vertical_sigma_m = std::sqrt(std::max(0.0, p_(2, 2)));
  return out;
}

std::optional<TrackedFix> TrackingFilter::Update(int64_t time_ns,
                                                 const std::vector<AnchorRange>& ranges,
                                                 const FixOptions& mode,
                                                 const CheckedFix* checked) {
  const Fix* raw = checked != nullptr ? &checked->fix : nullptr;
  const double dt_s = static_cast<double>(time_ns - time_ns_) * 1e-9;
  const bool restart = !started_ || dt_s > options_.restart_after_s ||
                       refused_in_a_row_ >= options_.restart_after_refused;
  if (restart) {
    if (raw == nullptr || !raw->position_m.allFinite()) {
      if (!started_) return std::nullopt;
      // No fix to restart from: keep predicting, refused.
    } else {
      Start(time_ns, *raw, mode);
      TrackedFix out = Output();
      out.restarted = true;
      out.ranges_used = raw->anchors_used;
      if (mode.dimensions == Dimensions::k2D) out.vertical_sigma_m = mode.tag_height_sigma_m;
      return out;
    }
  }
  Predict(dt_s);
  if (dt_s > 0) time_ns_ = time_ns;
  const Vector6 predicted_x = x_;
  const Matrix6 predicted_p = p_;
  TrackedFix out;
  // Ranges the checked fix found inconsistent are left out; the others face the gate.
  std::vector<const AnchorRange*> candidates;
  for (const AnchorRange& r : ranges) {
    if (checked != nullptr && std::binary_search(checked->excluded_anchors.begin(),
                                                 checked->excluded_anchors.end(), r.anchor_id)) {
      out.gated_anchors.push_back(r.anchor_id);
    } else {
      candidates.push_back(&r);
    }
  }
  // Every range against the prediction first, so one NLOS range cannot drag the state before
  // the others are judged.
  const double r2 = options_.range_sigma_m * options_.range_sigma_m;
  std::vector<const AnchorRange*> passed, gated;
  auto gate = [&] {
    passed.clear();
    gated.clear();
    for (const AnchorRange* r : candidates) {
      const Eigen::Vector3d d = x_.head<3>() - r->anchor_m;
      const double predicted = d.norm();
      if (predicted < 1e-6) continue;
      const Eigen::Vector3d u = d / predicted;
      const double s = u.dot(p_.topLeftCorner<3, 3>() * u) + r2;
      const bool inside = std::abs(r->range_m - predicted) <= options_.gate_sigma * std::sqrt(s);
      (inside ? passed : gated).push_back(r);
    }
  };
  gate();
  // Ranges refused while the checked fix (which left its NLOS anchors out) is far from the
  // prediction: the tag manoeuvred, and the ranges that still pass would drag the track along
  // the old velocity. Widen the whole state — the velocity learns the turn through the cross
  // terms — until the fix is about one sigma per coordinate away, and judge the ranges again.
  const int k = mode.dimensions == Dimensions::k2D ? 2 : 3;
  if (!gated.empty() && raw != nullptr && raw->position_m.allFinite()) {
    Eigen::Matrix3d c = p_.topLeftCorner<3, 3>();
    if (raw->covariance_m2.allFinite()) {
      c += raw->covariance_m2;
    } else {
      c += Eigen::Matrix3d::Identity() * std::pow(options_.range_sigma_m * raw->dop, 2) / k;
    }
    const Eigen::VectorXd d = (raw->position_m - x_.head<3>()).head(k);
    const double d2 = d.dot(c.topLeftCorner(k, k).ldlt().solve(d));
    // A turn can at most reverse the velocity within the epoch (plus max_accel); a fix farther
    // off than that is not a manoeuvre but a wrong fix (NLOS the checks missed) or a tag carried
    // off: refused, and after restart_after_refused such epochs the track restarts.
    const double speed = x_.tail<3>().head(k).norm();
    const double since_s = static_cast<double>(time_ns - updated_ns_) * 1e-9;  // refused ones too
    const double reachable_m =
        (2 * speed + options_.max_accel_mps2 * since_s) * since_s + 3 * std::sqrt(c.trace());
    if (std::isfinite(d2) && d2 > ChiSquareQuantile(k, options_.manoeuvre_confidence) &&
        d.norm() <= reachable_m) {
      p_ *= d2 / k;
      out.manoeuvre = true;
      gate();
    }
  }
  for (const AnchorRange* r : gated) out.gated_anchors.push_back(r->anchor_id);
  const bool enough = passed.size() >= 2 && 2 * passed.size() >= candidates.size();
  if (enough) {
    // Sequential scalar updates, each linearised at the state the previous one left.
    auto update = [&](const Eigen::Matrix<double, 1, 6>& h, double innovation, double variance) {
      const double s = (h * p_ * h.transpose())(0, 0) + variance;
      const Vector6 gain = p_ * h.transpose() / s;
      x_ += gain * innovation;
      // Joseph form: stays symmetric positive definite in floating point.
      const Matrix6 a = Matrix6::Identity() - gain * h;
      p_ = a * p_ * a.transpose() + gain * variance * gain.transpose();
    };
    for (const AnchorRange* r : passed) {
      const Eigen::Vector3d d = x_.head<3>() - r->anchor_m;
      const double predicted = d.norm();
      if (predicted < 1e-6) continue;
      Eigen::Matrix<double, 1, 6> h = Eigen::Matrix<double, 1, 6>::Zero();
      h.head<3>() = (d / predicted).transpose();
      update(h, r->range_m - predicted, r2);
    }
    std::optional<HeightPrior> height = mode.height_prior;
    if (mode.dimensions == Dimensions::k2D) {
      height = HeightPrior{mode.tag_height_m, kPlaneHeightSigmaM};
    }
    if (height) {
      Eigen::Matrix<double, 1, 6> h = Eigen::Matrix<double, 1, 6>::Zero();
      h(2) = 1;
      update(h, height->height_m - x_(2), height->sigma_m * height->sigma_m);
    }
  }
  const bool too_fast = x_.tail<3>().norm() > options_.max_speed_mps;
  if ((too_fast || !enough) && out.manoeuvre) {
    // The checked fix is far from the track and cannot be joined to it: the track went wrong
    // (it followed a fix with undetected NLOS, or the tag was carried off). Start again there;
    // waiting would keep a wrong velocity.
    Start(time_ns, *raw, mode);
    TrackedFix restarted = Output();
    restarted.restarted = true;
    restarted.manoeuvre = true;
    restarted.ranges_used = raw->anchors_used;
    restarted.gated_anchors = std::move(out.gated_anchors);
    if (mode.dimensions == Dimensions::k2D) restarted.vertical_sigma_m = mode.tag_height_sigma_m;
    return restarted;
  }
  if (!enough || too_fast || !x_.allFinite()) {
    x_ = predicted_x;
    p_ = predicted_p;
    ++refused_in_a_row_;
    TrackedFix refused = Output();
    refused.refused = true;
    refused.manoeuvre = out.manoeuvre;
    refused.gated_anchors = std::move(out.gated_anchors);
    if (mode.dimensions == Dimensions::k2D) refused.vertical_sigma_m = mode.tag_height_sigma_m;
    return refused;
  }
  refused_in_a_row_ = 0;
  updated_ns_ = time_ns;
  TrackedFix done = Output();
  done.ranges_used = static_cast<int>(passed.size());
  done.manoeuvre = out.manoeuvre;
  done.gated_anchors = std::move(out.gated_anchors);
  if (mode.dimensions == Dimensions::k2D) done.vertical_sigma_m = mode.tag_height_sigma_m;
  return done;
}

}  // namespace uwb::positioning
