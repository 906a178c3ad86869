// Fixes that are checked before they are served: the range residuals are tested against the
// known range noise (chi-square); a failing fix with anchors to spare is re-solved without one,
// two, ... anchors (NLOS makes ranges only longer, so a subset that drops a range found too
// short is not taken), and the passing subset with the smallest chi-square wins. A fix that
// still fails, or lies outside the site's anchor box by more than a margin, is marked, never
// served as good. Also picks the solve mode from the anchors' heights and the tag's height
// (2D at a known height, 3D with a height prior, or free 3D). Pure; thread-safe.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "server/core/positioning/trilateration.h"

namespace uwb::positioning {

enum class FixQuality {
  kGood,         // passed the residual test (perhaps after excluding anchors) inside the site
  kSuspect,      // no anchor subset passes the residual test: likely NLOS not identifiable
  kOutsideSite,  // beyond the anchors' box by more than the margin
};
std::string FixQualityName(FixQuality quality);  // "good", "suspect", "outside_site"

// The surveyed anchors of a site: their bounding box and the span of their heights.
struct Site {
  Eigen::Vector3d min_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d max_m = Eigen::Vector3d::Zero();
  double z_span_m() const { return max_m.z() - min_m.z(); }
};
Site MakeSite(const std::vector<Eigen::Vector3d>& anchors_m);

// What is known of the tag's height: a site default or the tag's own (registry).
struct TagHeight {
  double height_m = 0;
  double sigma_m = 0;    // 0: exact
  bool per_tag = false;  // the tag's own height: applied even when the anchors resolve z
};

struct CheckOptions {
  bool enabled = true;           // false: the plain LM fix, always kGood (the old path)
  double range_sigma_m = 0.023;  // known range noise, 1 sigma
  double confidence = 0.99;      // of the chi-square residual test
  int max_excluded = 3;          // anchors that may be dropped from one fix
  int min_dof = 2;               // ... keeping at least this many degrees of freedom
  // Two passing subsets whose fixes are farther apart than this many horizontal sigmas (plus
  // the floor) make the fix ambiguous (kSuspect).
  double ambiguity_sigmas = 4;
  double ambiguity_floor_m = 0.02;
  int max_subsets = 300;       // per number excluded; beyond it the search is greedy
  double site_margin_m = 1.0;  // how far outside the anchor box a fix may be
  // Anchors spanning less than this in z get the tag height as a constraint (2D at the height
  // when its sigma is 0, else a 3D fix with the height as a prior when sigma > 0).
  double planar_span_m = 0.5;     // below: never free 3D
  double prior_max_span_m = 1.0;  // below: a height with sigma > 0 is used as a prior
};

struct CheckedFix {
  Fix fix;
  FixQuality quality = FixQuality::kGood;
  std::vector<std::string> excluded_anchors;  // ids dropped from the fix, sorted
  std::vector<std::string> reasons;           // why excluded / why not good, for people
};

// The solve options this site and tag height call for.
FixOptions ModeFor(const Site& site, const TagHeight& height, const CheckOptions& check);

// SolveFix with the checks above. Errors as SolveFix (too few anchors, degenerate layout).
absl::StatusOr<CheckedFix> SolveCheckedFix(const std::vector<AnchorRange>& ranges, const Site& site,
                                           const FixOptions& options,
                                           const CheckOptions& check = {});

// Upper `confidence` quantile of chi-square with `dof` degrees of freedom (Wilson-Hilferty).
double ChiSquareQuantile(int dof, double confidence);

}  // namespace uwb::positioning
