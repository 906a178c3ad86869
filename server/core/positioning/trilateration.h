// Tag positions from ranges to anchors at known positions: the paper's linear least squares
// (eq. 15-19, the last anchor as reference) as the initial value, refined to the maximum-
// likelihood fix on the range residuals by Levenberg-Marquardt, with its quality (anchors used,
// residual RMS, DOP, covariance). 2D sites solve x, y at a known tag height. Pure; thread-safe.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"

namespace uwb::positioning {

struct AnchorRange {
  std::string anchor_id;
  Eigen::Vector3d anchor_m = Eigen::Vector3d::Zero();  // surveyed position, site frame
  double range_m = 0;                                  // calibrated tag-anchor distance
};

enum class Dimensions { k2D, k3D };

// A soft constraint on the tag's z (3D only): one pseudo-measurement z = height_m +- sigma_m.
struct HeightPrior {
  double height_m = 0;
  double sigma_m = 0.1;  // > 0
};

struct FixOptions {
  Dimensions dimensions = Dimensions::k3D;
  double tag_height_m = 0;        // 2D only: the z the tag is assumed to be at
  double tag_height_sigma_m = 0;  // 2D only: its uncertainty, reported as the vertical sigma
  // The known range noise (1 sigma, m). When > 0 the covariance is sigma^2 (J^T J)^-1 and the
  // fix's chi2 is computed; when 0 the covariance uses the residual variance.
  double range_sigma_m = 0;
  // 3D only: the tag's height as a pseudo-measurement (needs range_sigma_m > 0). With it,
  // anchors at one height (coplanar) still give a 3D fix, started from the 2D one at the prior.
  std::optional<HeightPrior> height_prior;
  // Also solve one range offset common to every anchor of the fix: the tag's own antenna delay
  // error (c x delta T_d / 2) when the tag is not calibrated. Needs one anchor more.
  bool estimate_range_bias = false;
  int max_iterations = 30;
  double tolerance_m = 1e-7;  // stop when a step moves the fix less than this
};

// What a fix with `o` solves: its coordinates (2 or 3) and the range bias when estimated.
int UnknownsOf(const FixOptions& o);

struct Fix {
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  int anchors_used = 0;
  double residual_rms_m = 0;  // RMS of range residuals at the fix
  // Dilution of precision: sqrt(trace((J^T J)^-1)): PDOP in 3D, HDOP in 2D. Position sigma is
  // about DOP x range sigma.
  double dop = 0;
  // Position covariance, m^2, from the residual variance (NaN without redundant anchors).
  Eigen::Matrix3d covariance_m2 = Eigen::Matrix3d::Zero();
  int iterations = 0;
  double range_bias_m = 0;  // the solved common offset (estimate_range_bias), else 0
  // With range_sigma_m: sum of squared normalised residuals (the prior's included) and its
  // degrees of freedom (measurements - unknowns); NaN / 0 without.
  double chi2 = 0;
  int dof = 0;
  // 1-sigma uncertainty from the covariance: horizontal sqrt(var x + var y), vertical sqrt(var
  // z) (2D: tag_height_sigma_m). NaN when unknown.
  double horizontal_sigma_m = 0;
  double vertical_sigma_m = 0;
  std::vector<double> residuals_m;  // per range, |p - a| + bias - range, in input order
};

// The paper's closed form (no range bias). FAILED_PRECONDITION with too few anchors (3 for 2D,
// 4 for 3D, one more with estimate_range_bias) or a degenerate layout (collinear anchors in 2D,
// coplanar in 3D), naming the anchors.
absl::StatusOr<Eigen::Vector3d> LinearFix(const std::vector<AnchorRange>& ranges,
                                          const FixOptions& options = {});

// LinearFix refined by Levenberg-Marquardt on the range residuals.
absl::StatusOr<Fix> SolveFix(const std::vector<AnchorRange>& ranges,
                             const FixOptions& options = {});

}  // namespace uwb::positioning
