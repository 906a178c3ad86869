// Tag positions from ranges to anchors at known positions: the paper's linear least squares
// (eq. 15-19, the last anchor as reference) as the initial value, refined to the maximum-
// likelihood fix on the range residuals by Levenberg-Marquardt, with its quality (anchors used,
// residual RMS, DOP, covariance). 2D sites solve x, y at a known tag height. Pure; thread-safe.
#pragma once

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

struct FixOptions {
  Dimensions dimensions = Dimensions::k3D;
  double tag_height_m = 0;  // 2D only: the z the tag is assumed to be at
  // Also solve one range offset common to every anchor of the fix: the tag's own antenna delay
  // error (c x delta T_d / 2) when the tag is not calibrated. Needs one anchor more.
  bool estimate_range_bias = false;
  int max_iterations = 30;
  double tolerance_m = 1e-7;  // stop when a step moves the fix less than this
};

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
