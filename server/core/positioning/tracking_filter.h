// A per-tag tracking filter: an extended Kalman filter on the ranges of each epoch with
// constant-velocity models (position and velocity, white acceleration noise) mixed as an
// interacting multiple model: a steady one with little acceleration, which smooths a walk, and a
// manoeuvring one with much; each epoch's ranges say how likely each is, and the estimate is
// their mixture. Between epochs it predicts; at an epoch it updates with the ranges that pass
// their innovation gate, and with the tag's height as a pseudo-measurement where the site cannot
// see z.
//  - A range longer than the prediction allows is a blocked direct path (NLOS) and is left out,
//    as are the anchors the epoch's checked fix excluded, unless a tight prediction accounts for
//    them (with several blocked ranges the fix can exclude a good one). Ranges that each pass
//    but together disagree with the prediction lose the one that disagrees most while a spare
//    range remains.
//  - A manoeuvre (turn, stop) shows as a checked fix far from the prediction, most ranges
//    refused, or a range refused for being short (a blocked path only lengthens a range): a
//    change of velocity of the size that explains the fix is added to the prediction's
//    covariance before the ranges are judged again, so the turn is followed within an epoch and
//    the velocity turns with it. When the epoch's fix is not good (ambiguous at speed, or NLOS
//    it could not single out) and most ranges are refused, that fix's distance sizes the turn,
//    and the ranges alone must then agree with a spare beyond the minimum.
//  - An epoch that would move the tag faster than `max_speed_mps`, or whose ranges mostly fail,
//    is not used (the prediction is served); after a gap, or several refused epochs, the track
//    restarts from the epoch's own fix.
// Its output is the filtered position with its covariance, beside the raw fix. Pure; one
// instance per tag; not thread-safe.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "server/core/positioning/checked_fix.h"

namespace uwb::positioning {

struct TrackingOptions {
  // Spectral density of the white acceleration, as its 1-sigma over a second (m/s^2), of the
  // steady model: how much a walk wanders. Low, so that a walk is smoothed.
  double accel_sigma_mps2 = 0.2;
  // The same for the manoeuvring model: a turn or a stop, up to a reversal within a second.
  double manoeuvre_accel_sigma_mps2 = 3;
  // Mean time spent in each model before switching (the models' Markov chain).
  double steady_sojourn_s = 5;
  double manoeuvre_sojourn_s = 0.5;
  double range_sigma_m = 0.023;   // the ranging noise (1 sigma)
  double gate_sigma = 3.0;        // a range whose innovation exceeds this many sigmas is refused
  double max_speed_mps = 10;      // an epoch implying a faster move is refused
  double max_accel_mps2 = 10;     // beyond a velocity reversal, what a manoeuvre may add
  double restart_after_s = 2.0;   // a gap this long restarts the track from the next fix
  int restart_after_refused = 3;  // consecutive refused epochs before a restart
  // When ranges fail the gate, a checked fix whose squared Mahalanobis distance from the
  // prediction exceeds this chi-square quantile (2 or 3 coordinates) is a manoeuvre; and ranges
  // whose joint normalised innovation exceeds it (their count's degrees of freedom) disagree.
  double manoeuvre_confidence = 0.999;
};

struct TrackedFix {
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity_mps = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance_m2 = Eigen::Matrix3d::Zero();  // of the position
  double horizontal_sigma_m = 0;                            // sqrt(var x + var y)
  double vertical_sigma_m = 0;                              // sqrt(var z)
  int ranges_used = 0;
  std::vector<std::string> gated_anchors;  // ranges refused by the innovation gate
  bool restarted = false;                  // the track (re)started at this epoch
  bool refused = false;                    // the epoch was not used: a prediction only
  bool manoeuvre = false;                  // a turn was added to the prediction's covariance
};

class TrackingFilter {
 public:
  explicit TrackingFilter(TrackingOptions options = {}) : options_(options) {}

  // One epoch at `time_ns`: its ranges, the mode its raw fix was solved in (2D: z held at the
  // tag height; a height prior is used as a pseudo-measurement), and its checked fix (nullptr
  // when none could be solved). Only a good fix starts or restarts the track or excludes
  // anchors; one that is not good only hints how far off a prediction most ranges refuse is.
  // Returns nothing before the track has started.
  std::optional<TrackedFix> Update(int64_t time_ns, const std::vector<AnchorRange>& ranges,
                                   const FixOptions& mode, const CheckedFix* raw);

  bool started() const { return started_; }

 private:
  using Vector6 = Eigen::Matrix<double, 6, 1>;
  using Matrix6 = Eigen::Matrix<double, 6, 6>;
  struct Model {
    Vector6 x = Vector6::Zero();
    Matrix6 p = Matrix6::Zero();
    double probability = 0;
  };
  void Start(int64_t time_ns, const Fix& raw, const FixOptions& mode);
  void MixAndPredict(double dt_s);
  void Combine();  // x_, p_ from the models
  TrackedFix Output() const;

  const TrackingOptions options_;
  bool started_ = false;
  int64_t time_ns_ = 0;     // of the state
  int64_t updated_ns_ = 0;  // of the last epoch used
  int refused_in_a_row_ = 0;
  Model models_[2];              // steady, manoeuvring
  Vector6 x_ = Vector6::Zero();  // their mixture: x, y, z, vx, vy, vz
  Matrix6 p_ = Matrix6::Zero();
};

}  // namespace uwb::positioning
