#include "server/core/positioning/trilateration.h"

#include <cmath>
#include <limits>

#include "Eigen/Dense"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/core/status_macros.h"

namespace uwb::positioning {
namespace {

// Solved coordinates (the range bias, when estimated, is one more unknown after them).
int Coordinates(const FixOptions& o) { return o.dimensions == Dimensions::k2D ? 2 : 3; }

std::string AnchorList(const std::vector<AnchorRange>& ranges) {
  std::vector<std::string> ids;
  for (const AnchorRange& r : ranges) ids.push_back(r.anchor_id);
  return absl::StrJoin(ids, ",");
}

}  // namespace

int UnknownsOf(const FixOptions& o) { return Coordinates(o) + (o.estimate_range_bias ? 1 : 0); }

namespace {

absl::Status CheckInput(const std::vector<AnchorRange>& ranges, const FixOptions& o) {
  const int needed = UnknownsOf(o) + 1;
  if (static_cast<int>(ranges.size()) < needed) {
    return absl::FailedPreconditionError(absl::StrCat(
        "a ", Coordinates(o), "D fix", o.estimate_range_bias ? " with a range bias" : "",
        " needs ranges to at least ", needed, " anchors; got ", ranges.size(), " (",
        AnchorList(ranges), ")"));
  }
  for (const AnchorRange& r : ranges) {
    if (!std::isfinite(r.range_m) || r.range_m < 0 || !r.anchor_m.allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("anchor ", r.anchor_id, ": range ", r.range_m,
                                                     " m is not a finite distance >= 0"));
    }
  }
  return absl::OkStatus();
}

bool UsesPrior(const FixOptions& o) {
  return o.dimensions == Dimensions::k3D && o.height_prior && o.range_sigma_m > 0;
}

// At most 3 coordinates and the bias: fixed-capacity types keep the solver off the heap.
using Normal = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>;
using Gradient = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1>;

// The normal equations of the residuals r_i = |p - a_i| + bias - d_i over the unknowns
// (coordinates, then the bias when estimated): J^T J, J^T r and the cost r^T r, accumulated row
// by row without forming J. With a height prior one more row, (z - h) x sigma_range / sigma_h,
// so every row is in metres of range at unit weight. `residuals` (if given) gets the n ranges'.
double Accumulate(const std::vector<AnchorRange>& ranges, const Eigen::Vector3d& p, double bias,
                  const FixOptions& o, Normal& jtj, Gradient& jtr,
                  std::vector<double>* residuals = nullptr) {
  const int k = Coordinates(o);
  const int u = UnknownsOf(o);
  jtj.setZero(u, u);
  jtr.setZero(u);
  double cost = 0;
  Gradient row(u);
  for (const AnchorRange& range : ranges) {
    const Eigen::Vector3d delta = p - range.anchor_m;
    const double distance = std::max(delta.norm(), 1e-9);
    const double r = distance + bias - range.range_m;
    row.head(k) = (delta / distance).head(k);
    if (o.estimate_range_bias) row(k) = 1.0;
    jtj.noalias() += row * row.transpose();
    jtr += row * r;
    cost += r * r;
    if (residuals != nullptr) residuals->push_back(r);
  }
  if (UsesPrior(o)) {
    const double w = o.range_sigma_m / o.height_prior->sigma_m;
    const double r = (p.z() - o.height_prior->height_m) * w;
    jtj(2, 2) += w * w;
    jtr(2) += w * r;
    cost += r * r;
  }
  return cost;
}

}  // namespace

namespace {

// Eq. 15-19 with the matrices of type `Matrix` (fixed capacity for the usual anchor counts, so
// no heap; dynamic beyond).
template <typename Matrix, typename Vector>
absl::StatusOr<Eigen::Vector3d> SolveLinear(const std::vector<AnchorRange>& ranges,
                                            const FixOptions& o) {
  const int k = Coordinates(o);
  const int n = static_cast<int>(ranges.size());
  const AnchorRange& ref = ranges.back();
  // In 2D every range is first reduced to the tag's plane: d^2 - (z_a - z_tag)^2.
  auto planar_d2 = [&](const AnchorRange& r) {
    const double dz = o.dimensions == Dimensions::k2D ? r.anchor_m.z() - o.tag_height_m : 0.0;
    return r.range_m * r.range_m - dz * dz;
  };
  Matrix a(n - 1, k);
  Vector b(n - 1);
  const Eigen::Vector3d& an = ref.anchor_m;
  const double an2 = an.head(k).squaredNorm();
  for (int i = 0; i < n - 1; ++i) {
    const Eigen::Vector3d& ai = ranges[i].anchor_m;
    a.row(i) = 2.0 * (ai - an).head(k).transpose();
    b(i) = ai.head(k).squaredNorm() - an2 + planar_d2(ref) - planar_d2(ranges[i]);
  }
  Eigen::ColPivHouseholderQR<Matrix> qr(a);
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

constexpr int kStackAnchors = 32;

}  // namespace

absl::StatusOr<Eigen::Vector3d> LinearFix(const std::vector<AnchorRange>& ranges,
                                          const FixOptions& o) {
  UWB_RETURN_IF_ERROR(CheckInput(ranges, o));
  if (ranges.size() <= kStackAnchors + 1) {
    return SolveLinear<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kStackAnchors, 3>,
                       Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kStackAnchors, 1>>(ranges, o);
  }
  return SolveLinear<Eigen::MatrixXd, Eigen::VectorXd>(ranges, o);
}

absl::StatusOr<Fix> SolveFix(const std::vector<AnchorRange>& ranges, const FixOptions& o) {
  if (o.height_prior && !(o.height_prior->sigma_m > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("height prior sigma ", o.height_prior->sigma_m, " m is not > 0"));
  }
  absl::StatusOr<Eigen::Vector3d> initial = LinearFix(ranges, o);
  if (!initial.ok() && UsesPrior(o) &&
      initial.status().code() != absl::StatusCode::kInvalidArgument) {
    // Anchors at one height: start from the planar fix at the prior's height.
    FixOptions planar = o;
    planar.dimensions = Dimensions::k2D;
    planar.tag_height_m = o.height_prior->height_m;
    planar.estimate_range_bias = false;
    initial = LinearFix(ranges, planar);
  }
  if (!initial.ok()) return initial.status();
  const int k = Coordinates(o);
  const int unknowns = UnknownsOf(o);
  Fix fix;
  fix.position_m = *initial;
  fix.anchors_used = static_cast<int>(ranges.size());
  Normal jtj, jtj_new;
  Gradient jtr, jtr_new;
  double cost = Accumulate(ranges, fix.position_m, fix.range_bias_m, o, jtj, jtr);
  double lambda = 1e-3;
  for (fix.iterations = 0; fix.iterations < o.max_iterations; ++fix.iterations) {
    Normal damped = jtj;
    damped.diagonal() += lambda * jtj.diagonal();
    damped.diagonal().array() += 1e-12;  // coplanar anchors without a prior: keep it solvable
    const Gradient step = damped.ldlt().solve(-jtr);
    Eigen::Vector3d candidate = fix.position_m;
    candidate.head(k) += step.head(k);
    const double candidate_bias = o.estimate_range_bias ? fix.range_bias_m + step(k) : 0.0;
    const double candidate_cost =
        Accumulate(ranges, candidate, candidate_bias, o, jtj_new, jtr_new);
    if (candidate_cost < cost) {
      fix.position_m = candidate;
      fix.range_bias_m = candidate_bias;
      jtj = jtj_new;
      jtr = jtr_new;
      cost = candidate_cost;
      lambda = std::max(lambda / 10, 1e-12);
      if (step.norm() < o.tolerance_m) break;
    } else {
      lambda *= 10;
      if (lambda > 1e12) break;  // no downhill step left: at the minimum
    }
  }
  const int n = fix.anchors_used;
  fix.residuals_m.reserve(static_cast<size_t>(n));
  Accumulate(ranges, fix.position_m, fix.range_bias_m, o, jtj, jtr, &fix.residuals_m);
  double range_cost = 0;
  for (double r : fix.residuals_m) range_cost += r * r;
  fix.residual_rms_m = std::sqrt(range_cost / n);
  const int measurements = n + (UsesPrior(o) ? 1 : 0);
  fix.dof = measurements - unknowns;
  // The position block of (J^T J)^-1: with a bias, its uncertainty is folded in.
  const Normal inverse = jtj.inverse();
  const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 3, 3> position_inverse =
      inverse.topLeftCorner(k, k);
  fix.dop = std::sqrt(position_inverse.trace());  // with a prior, its information included
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  double variance = kNaN;
  if (o.range_sigma_m > 0) {
    variance = o.range_sigma_m * o.range_sigma_m;
    fix.chi2 = cost / variance;
  } else {
    fix.chi2 = kNaN;
    if (n > unknowns) variance = cost / (n - unknowns);
  }
  fix.covariance_m2.topLeftCorner(k, k) = variance * position_inverse;
  fix.horizontal_sigma_m = std::sqrt(fix.covariance_m2(0, 0) + fix.covariance_m2(1, 1));
  fix.vertical_sigma_m = k == 3 ? std::sqrt(fix.covariance_m2(2, 2)) : o.tag_height_sigma_m;
  return fix;
}

}  // namespace uwb::positioning
