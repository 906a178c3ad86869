#include "server/core/positioning/tracking_filter.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "Eigen/Dense"

namespace uwb::positioning {
namespace {

// z is not seen by a 2D site's ranges: hold it at the tag height this firmly.
constexpr double kPlaneHeightSigmaM = 0.01;

// A range's prediction from a state (x, y, z, vx, vy, vz) and its gradient.
struct RangeModel {
  double predicted_m = 0;
  Eigen::Matrix<double, 1, 6> h = Eigen::Matrix<double, 1, 6>::Zero();
  bool usable = false;  // not on top of the anchor
};
RangeModel ModelRange(const Eigen::Matrix<double, 6, 1>& x, const AnchorRange& r) {
  RangeModel m;
  const Eigen::Vector3d d = x.head<3>() - r.anchor_m;
  m.predicted_m = d.norm();
  if (m.predicted_m < 1e-6) return m;
  const Eigen::Vector3d u = d / m.predicted_m;
  m.h.head<3>() = u.transpose();
  m.usable = true;
  return m;
}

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
  // Nothing is known of the velocity yet but that it is below the speed gate, nor whether the
  // tag is walking steadily or turning.
  p_.bottomRightCorner<3, 3>() =
      Eigen::Matrix3d::Identity() * std::pow(options_.max_speed_mps / 3, 2);
  for (Model& m : models_) m = {x_, p_, 0.5};
}

void TrackingFilter::MixAndPredict(double dt_s) {
  if (dt_s <= 0) return;
  // The chance of leaving each model within dt, from its mean sojourn.
  const double leave[2] = {-std::expm1(-dt_s / options_.steady_sojourn_s),
                           -std::expm1(-dt_s / options_.manoeuvre_sojourn_s)};
  auto transition = [&](int from, int to) { return from == to ? 1 - leave[from] : leave[from]; };
  const double accel[2] = {options_.accel_sigma_mps2, options_.manoeuvre_accel_sigma_mps2};
  Model next[2];
  for (int to = 0; to < 2; ++to) {
    Model& m = next[to];
    for (int from = 0; from < 2; ++from)
      m.probability += transition(from, to) * models_[from].probability;
    if (m.probability <= 0) m.probability = 1e-12;  // keep both models alive
    m.x.setZero();
    double w[2];
    for (int from = 0; from < 2; ++from) {
      w[from] = transition(from, to) * models_[from].probability / m.probability;
      m.x += w[from] * models_[from].x;
    }
    m.p.setZero();
    for (int from = 0; from < 2; ++from) {
      const Vector6 spread = models_[from].x - m.x;
      m.p += w[from] * (models_[from].p + spread * spread.transpose());
    }
    // Constant velocity over dt with white acceleration of this model's density.
    Matrix6 f = Matrix6::Identity();
    f.topRightCorner<3, 3>() = Eigen::Matrix3d::Identity() * dt_s;
    const double q = accel[to] * accel[to];
    const Eigen::Matrix3d i3 = Eigen::Matrix3d::Identity();
    Matrix6 noise;
    noise << i3 * (q * dt_s * dt_s * dt_s / 3), i3 * (q * dt_s * dt_s / 2),
        i3 * (q * dt_s * dt_s / 2), i3 * (q * dt_s);
    m.x = f * m.x;
    m.p = f * m.p * f.transpose() + noise;
  }
  models_[0] = next[0];
  models_[1] = next[1];
  Combine();
}

void TrackingFilter::Combine() {
  const double total = models_[0].probability + models_[1].probability;
  x_.setZero();
  for (const Model& m : models_) x_ += (m.probability / total) * m.x;
  p_.setZero();
  for (const Model& m : models_) {
    const Vector6 spread = m.x - x_;
    p_ += (m.probability / total) * (m.p + spread * spread.transpose());
  }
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
  // A good fix may start the track, restart it and say where a turn went; one that is not good
  // (ambiguous, or failing its residual test) only hints how far off the prediction may be.
  const bool good = checked != nullptr && checked->quality == FixQuality::kGood &&
                    checked->fix.position_m.allFinite();
  const Fix* raw = good ? &checked->fix : nullptr;
  const Fix* hint =
      !good && checked != nullptr && checked->fix.position_m.allFinite() ? &checked->fix : nullptr;
  const double dt_s = static_cast<double>(time_ns - time_ns_) * 1e-9;
  const bool restart = !started_ || dt_s > options_.restart_after_s ||
                       refused_in_a_row_ >= options_.restart_after_refused;
  if (restart) {
    if (raw == nullptr) {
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
  MixAndPredict(dt_s);
  if (dt_s > 0) time_ns_ = time_ns;
  const Vector6 predicted_x = x_;
  const Matrix6 predicted_p = p_;
  const Model predicted[2] = {models_[0], models_[1]};
  TrackedFix out;
  // Ranges the checked fix found inconsistent are left out unless the prediction, when it
  // knows the position better than one range does, accounts for them: with several NLOS
  // ranges the fix can exclude a good one and keep a blocked one, and the track then tells them
  // apart. The others face the gate.
  std::vector<const AnchorRange*> candidates, excluded;
  for (const AnchorRange& r : ranges) {
    const bool out_of_fix =
        good && std::binary_search(checked->excluded_anchors.begin(),
                                   checked->excluded_anchors.end(), r.anchor_id);
    (out_of_fix ? excluded : candidates).push_back(&r);
  }
  // Every range against the prediction first, so one NLOS range cannot drag the state before
  // the others are judged.
  const double r2 = options_.range_sigma_m * options_.range_sigma_m;
  std::vector<const AnchorRange*> passed, gated, left_out;
  int short_of_prediction = 0;  // gated ranges shorter than predicted
  auto gate = [&] {
    passed.clear();
    gated.clear();
    left_out.clear();
    short_of_prediction = 0;
    auto judge = [&](const AnchorRange* r, bool out_of_fix) {
      const RangeModel m = ModelRange(x_, *r);
      if (!m.usable) return;
      const double predicted = m.predicted_m;
      const double along = m.h.dot(p_ * m.h.transpose());
      const bool inside =
          std::abs(r->range_m - predicted) <= options_.gate_sigma * std::sqrt(along + r2);
      if (!out_of_fix) {
        (inside ? passed : gated).push_back(r);
        if (!inside && r->range_m < predicted) ++short_of_prediction;
      } else {
        (inside && along <= r2 ? passed : left_out).push_back(r);
      }
    };
    for (const AnchorRange* r : candidates) judge(r, false);
    for (const AnchorRange* r : excluded) judge(r, true);
  };
  gate();
  const int k = mode.dimensions == Dimensions::k2D ? 2 : 3;
  // Ranges jointly against the prediction: the normalised innovation squared, with the
  // prediction's covariance shared between them. Each range within its gate, together they
  // may still say the prediction is off (a turn shows as every range a little off) or that one
  // of them is blocked (a wide gate lets NLOS through).
  auto nis = [&](const std::vector<const AnchorRange*>& set) {
    const int n = static_cast<int>(set.size());
    Eigen::MatrixXd h(n, 6);
    Eigen::VectorXd innovation(n);
    for (int i = 0; i < n; ++i) {
      const RangeModel m = ModelRange(x_, *set[i]);
      h.row(i) = m.h;
      innovation(i) = set[i]->range_m - m.predicted_m;
    }
    const Eigen::MatrixXd s = h * p_ * h.transpose() + Eigen::MatrixXd::Identity(n, n) * r2;
    return innovation.dot(s.ldlt().solve(innovation));
  };
  auto inconsistent = [&](const std::vector<const AnchorRange*>& set) {
    return !set.empty() && nis(set) > ChiSquareQuantile(static_cast<int>(set.size()),
                                                        options_.manoeuvre_confidence);
  };
  // Ranges refused, or disagreeing together: the tag may have manoeuvred, and the ranges that
  // still pass would drag the track along the old velocity. Add the turn to the prediction's
  // covariance and judge the ranges again.
  const bool passed_disagree = inconsistent(passed);
  const double speed = x_.tail<3>().head(k).norm();
  const double since_s = static_cast<double>(time_ns - updated_ns_) * 1e-9;  // refused ones too
  const double speed_sigma = std::sqrt(p_.bottomRightCorner<3, 3>().topLeftCorner(k, k).trace());
  const double kick_s = std::max(since_s, 1e-3);
  // The largest change of velocity a turn makes: a reversal of the current speed (plus
  // max_accel). A noisy fix is not a faster turn.
  const double reversal = 2 * (speed + speed_sigma) + options_.max_accel_mps2 * kick_s;
  // A turn is a change of velocity at some moment since the last epoch used. With the moment
  // uniform over the interval the position moves by the change times since/2 on average
  // (variance since^2/3, correlation sqrt(3)/2 with the change), so the update that brings the
  // position to where the ranges say turns the velocity with it and leaves it uncertain by half
  // the change, which the next epochs settle.
  auto add_turn = [&](double position_var) {
    const double velocity_var =
        std::min(3 * position_var / (kick_s * kick_s), reversal * reversal / k);
    const double covariance = std::sqrt(0.75 * position_var * velocity_var);
    Matrix6 kick = Matrix6::Zero();
    for (int c = 0; c < k; ++c) {
      kick(c, c) = position_var;
      kick(c, 3 + c) = kick(3 + c, c) = covariance;
      kick(3 + c, 3 + c) = velocity_var;
    }
    p_ += kick;
    for (Model& m : models_) m.p += kick;
    out.manoeuvre = true;
    gate();
  };
  // Most ranges refused is evidence of a turn. Beside a good fix, so is a range refused for
  // being short (short_of_prediction): a blocked path only ever lengthens a range, so a short one
  // says the prediction is off, not the range.
  const bool most_refused = 2 * gated.size() > candidates.size();
  bool fix_far = false;  // the good checked fix is beyond the prediction's covariance
  bool turned_on_hint = false;
  if ((!gated.empty() || passed_disagree) && raw != nullptr) {
    // A good checked fix (which left its NLOS anchors out) says where the tag went: the turn
    // added is the one that explains the offset.
    Eigen::Matrix3d c = p_.topLeftCorner<3, 3>();
    if (raw->covariance_m2.allFinite()) {
      c += raw->covariance_m2;
    } else {
      c += Eigen::Matrix3d::Identity() * std::pow(options_.range_sigma_m * raw->dop, 2) / k;
    }
    const Eigen::VectorXd d = (raw->position_m - x_.head<3>()).head(k);
    const double d2 = d.dot(c.topLeftCorner(k, k).ldlt().solve(d));
    // A fix farther off than a reversal reaches is not a manoeuvre but a wrong fix (NLOS the
    // checks missed) or a tag carried off: refused, and after restart_after_refused such
    // epochs the track restarts.
    const double reachable_m =
        (2 * speed + 3 * speed_sigma + options_.max_accel_mps2 * since_s) * since_s +
        3 * std::sqrt(c.trace());
    fix_far = std::isfinite(d2) && d2 > ChiSquareQuantile(k, options_.manoeuvre_confidence);
    if (std::isfinite(d2) &&
        (fix_far || most_refused || short_of_prediction > 0 || passed_disagree) &&
        d.norm() <= reachable_m) {
      add_turn(d.squaredNorm() / k);
    }
  } else if (most_refused && hint != nullptr) {
    turned_on_hint = true;
    // No good fix says where, but most ranges say the prediction is off, and the epoch's fix
    // that did not pass its checks (ambiguous, or NLOS it could not single out) says roughly
    // by how much. Widen the prediction by a turn of that size, at most the largest the speed
    // allows: the ranges that then agree place the tag (the pruning below drops a blocked one).
    // Without this a track that missed a reversal at speed would be refused epoch after epoch,
    // its prediction running away at twice the speed until a good fix restarts it.
    const double offset_m = (hint->position_m - x_.head<3>()).head(k).norm();
    add_turn(std::min(offset_m * offset_m, reversal * reversal * kick_s * kick_s / 3) / k);
  }
  // Passed ranges that do not agree with each other and the prediction: leave out the one whose
  // removal agrees best, while the rest keep a spare range; if they still disagree the epoch is
  // not used.
  bool agree = true;
  while (inconsistent(passed)) {
    if (static_cast<int>(passed.size()) <= k + 1) {
      agree = false;
      break;
    }
    size_t worst = 0;
    double best_nis = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < passed.size(); ++i) {
      std::vector<const AnchorRange*> rest = passed;
      rest.erase(rest.begin() + static_cast<std::ptrdiff_t>(i));
      const double v = nis(rest);
      if (v < best_nis) best_nis = v, worst = i;
    }
    gated.push_back(passed[worst]);
    passed.erase(passed.begin() + static_cast<std::ptrdiff_t>(worst));
  }
  for (const AnchorRange* r : left_out) out.gated_anchors.push_back(r->anchor_id);
  for (const AnchorRange* r : gated) out.gated_anchors.push_back(r->anchor_id);
  // A turn added on a hint alone lets the ranges place the tag nearly unaided; half of them
  // blocked can then agree on a wrong place, so the ranges kept must check each other twice
  // over (two beyond the coordinates), or the epoch is not used.
  const bool enough = agree && passed.size() >= 2 && 2 * passed.size() >= candidates.size() &&
                      (!turned_on_hint || static_cast<int>(passed.size()) >= k + 2);
  if (enough) {
    std::optional<HeightPrior> height = mode.height_prior;
    if (mode.dimensions == Dimensions::k2D) {
      height = HeightPrior{mode.tag_height_m, kPlaneHeightSigmaM};
    }
    // Each model takes the same ranges; how well its prediction explained them (the log of the
    // innovations' likelihood) reweighs it.
    double log_likelihood[2] = {0, 0};
    for (int j = 0; j < 2; ++j) {
      Model& m = models_[j];
      // Sequential scalar updates, each linearised at the state the previous one left.
      auto update = [&](const Eigen::Matrix<double, 1, 6>& h, double innovation, double variance) {
        const Vector6 ph = m.p * h.transpose();
        const double s = h.dot(ph) + variance;
        log_likelihood[j] -= 0.5 * (innovation * innovation / s + std::log(s));
        const Vector6 gain = ph / s;
        m.x += gain * innovation;
        // Joseph form: stays symmetric positive definite in floating point, also after a turn
        // made the velocity's variance many orders above a range's.
        const Matrix6 a = Matrix6::Identity() - gain * h;
        m.p = a * m.p * a.transpose() + gain * variance * gain.transpose();
      };
      for (const AnchorRange* r : passed) {
        const RangeModel range = ModelRange(m.x, *r);
        if (range.usable) update(range.h, r->range_m - range.predicted_m, r2);
      }
      if (height) {
        Eigen::Matrix<double, 1, 6> h = Eigen::Matrix<double, 1, 6>::Zero();
        h(2) = 1;
        update(h, height->height_m - m.x(2), height->sigma_m * height->sigma_m);
      }
    }
    const double best = std::max(log_likelihood[0], log_likelihood[1]);
    for (int j = 0; j < 2; ++j) {
      models_[j].probability *= std::exp(log_likelihood[j] - best);
      models_[j].probability = std::max(models_[j].probability, 1e-12);
    }
    const double total = models_[0].probability + models_[1].probability;
    for (Model& m : models_) m.probability /= total;
    Combine();
  }
  const bool too_fast = x_.tail<3>().norm() > options_.max_speed_mps;
  if ((too_fast || !enough) && out.manoeuvre && fix_far) {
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
    models_[0] = predicted[0];
    models_[1] = predicted[1];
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
