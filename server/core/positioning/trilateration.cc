#include "server/core/positioning/trilateration.h"

#include <cmath>
#include <limits>

#include "Eigen/Dense"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace uwb::positioning {
namespace {

int Unknowns(const FixOptions& o) { return o.dimensions == Dimensions::k2D ? 2 : 3; }

std::string AnchorList(const std::vector<AnchorRange>& ranges) {
  std::vector<std::string> ids;
  for (const AnchorRange& r : ranges) ids.push_back(r.anchor_id);
  return absl::StrJoin(ids, ",");
}

absl::Status CheckInput(const std::vector<AnchorRange>& ranges, const FixOptions& o) {
  const int needed = Unknowns(o) + 1;
  if (static_cast<int>(ranges.size()) < needed) {
    return absl::FailedPreconditionError(
        absl::StrCat("a ", Unknowns(o), "D fix needs ranges to at least ", needed, " anchors; got ",
                     ranges.size(), " (", AnchorList(ranges), ")"));
  }
  for (const AnchorRange& r : ranges) {
    if (!std::isfinite(r.range_m) || r.range_m < 0 || !r.anchor_m.allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("anchor ", r.anchor_id, ": range ", r.range_m,
                                                     " m is not a finite distance >= 0"));
    }
  }
  return absl::OkStatus();
}

// Residuals r_i = |p - a_i| - d_i and their Jacobian over the solved coordinates.
void Linearize(const std::vector<AnchorRange>& ranges, const Eigen::Vector3d& p, int unknowns,
               Eigen::VectorXd& residual, Eigen::MatrixXd& jacobian) {
  const int n = static_cast<int>(ranges.size());
  residual.resize(n);
  jacobian.resize(n, unknowns);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d delta = p - ranges[i].anchor_m;
    const double distance = std::max(delta.norm(), 1e-9);
    residual(i) = distance - ranges[i].range_m;
    jacobian.row(i) = (delta / distance).head(unknowns).transpose();
  }
}

}  // namespace

absl::StatusOr<Eigen::Vector3d> LinearFix(const std::vector<AnchorRange>& ranges,
                                          const FixOptions& o) {
  if (absl::Status s = CheckInput(ranges, o); !s.ok()) return s;
  const int k = Unknowns(o);
  const int n = static_cast<int>(ranges.size());
  const AnchorRange& ref = ranges.back();
  // In 2D every range is first reduced to the tag's plane: d^2 - (z_a - z_tag)^2.
  auto planar_d2 = [&](const AnchorRange& r) {
    const double dz = o.dimensions == Dimensions::k2D ? r.anchor_m.z() - o.tag_height_m : 0.0;
    return r.range_m * r.range_m - dz * dz;
  };
  Eigen::MatrixXd a(n - 1, k);
  Eigen::VectorXd b(n - 1);
  for (int i = 0; i < n - 1; ++i) {
    const Eigen::VectorXd ai = ranges[i].anchor_m.head(k), an = ref.anchor_m.head(k);
    a.row(i) = 2.0 * (ai - an).transpose();
    b(i) = ai.squaredNorm() - an.squaredNorm() + planar_d2(ref) - planar_d2(ranges[i]);
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
  qr.setThreshold(1e-9);
  if (qr.rank() < k) {
    return absl::FailedPreconditionError(absl::StrCat(
        "anchors ", AnchorList(ranges), " are ", k == 2 ? "collinear" : "coplanar",
        ": they cannot fix ", k, " coordinates",
        k == 3 ? "; solve in 2D at a known tag height, or add an anchor off their plane" : ""));
  }
  Eigen::Vector3d p = Eigen::Vector3d::Constant(o.tag_height_m);
  p.head(k) = qr.solve(b);
  return p;
}

absl::StatusOr<Fix> SolveFix(const std::vector<AnchorRange>& ranges, const FixOptions& o) {
  absl::StatusOr<Eigen::Vector3d> initial = LinearFix(ranges, o);
  if (!initial.ok()) return initial.status();
  const int k = Unknowns(o);
  Fix fix;
  fix.position_m = *initial;
  fix.anchors_used = static_cast<int>(ranges.size());
  Eigen::VectorXd r;
  Eigen::MatrixXd j;
  Linearize(ranges, fix.position_m, k, r, j);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  for (fix.iterations = 0; fix.iterations < o.max_iterations; ++fix.iterations) {
    const Eigen::MatrixXd jtj = j.transpose() * j;
    const Eigen::VectorXd gradient = j.transpose() * r;
    Eigen::MatrixXd damped = jtj;
    damped.diagonal() += lambda * jtj.diagonal();
    const Eigen::VectorXd step = damped.ldlt().solve(-gradient);
    Eigen::Vector3d candidate = fix.position_m;
    candidate.head(k) += step;
    Eigen::VectorXd r_new;
    Eigen::MatrixXd j_new;
    Linearize(ranges, candidate, k, r_new, j_new);
    if (r_new.squaredNorm() < cost) {
      fix.position_m = candidate;
      r = r_new;
      j = j_new;
      cost = r.squaredNorm();
      lambda = std::max(lambda / 10, 1e-12);
      if (step.norm() < o.tolerance_m) break;
    } else {
      lambda *= 10;
      if (lambda > 1e12) break;  // no downhill step left: at the minimum
    }
  }
  const int n = fix.anchors_used;
  fix.residual_rms_m = std::sqrt(cost / n);
  const Eigen::MatrixXd inverse = (j.transpose() * j).inverse();
  fix.dop = std::sqrt(inverse.trace());
  const double variance = n > k ? cost / (n - k) : std::numeric_limits<double>::quiet_NaN();
  fix.covariance_m2.topLeftCorner(k, k) = variance * inverse;
  return fix;
}

}  // namespace uwb::positioning
