#include "server/core/positioning/checked_fix.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "server/core/status_macros.h"

namespace uwb::positioning {
namespace {

// One anchor subset's fix and what its checks said.
struct Candidate {
  Fix fix;
  std::vector<int> excluded;  // indices into the ranges
  bool passes = false;        // chi-square within the quantile
  bool one_sided = true;      // no excluded range is significantly short of the fix
  double outside_m = 0;       // distance beyond the site box (+ margin applies later)
  double threshold = 0;       // the chi-square quantile it was tested against
};

// Standard normal upper quantile by bisection on erfc. 80 erfc calls cost microseconds, more
// than a fix: the last four confidences asked for are remembered per thread (a few are in use
// at once: the fix checks', the tracking filter's).
double NormalQuantile(double confidence) {
  struct Cached {
    double confidence = -1, quantile = 0;
  };
  thread_local Cached cache[4];
  thread_local int next = 0;
  for (const Cached& c : cache) {
    if (c.confidence == confidence) return c.quantile;
  }
  double lo = 0, hi = 10;
  for (int k = 0; k < 80; ++k) {
    const double mid = (lo + hi) / 2;
    (0.5 * std::erfc(mid / std::sqrt(2.0)) > 1 - confidence ? lo : hi) = mid;
  }
  cache[next] = {confidence, (lo + hi) / 2};
  next = (next + 1) % 4;
  return (lo + hi) / 2;
}

// How far beyond the anchors' box. Anchors spanning little height say nothing of the tag's z
// (ceiling anchors, tags below): there the prior's height is the reference, if any.
double OutsideM(const Site& site, const Eigen::Vector3d& p, const FixOptions& o,
                const CheckOptions& check) {
  Eigen::Vector3d d = (site.min_m - p).cwiseMax(p - site.max_m).cwiseMax(0.0);
  if (o.dimensions == Dimensions::k2D) {
    d.z() = 0;
  } else if (site.z_span_m() < check.prior_max_span_m) {
    d.z() = o.height_prior ? std::abs(p.z() - o.height_prior->height_m) : 0.0;
  }
  return d.norm();
}

int PriorRows(const FixOptions& o) {
  return o.dimensions == Dimensions::k3D && o.height_prior && o.range_sigma_m > 0 ? 1 : 0;
}

absl::StatusOr<Candidate> Evaluate(const std::vector<AnchorRange>& ranges,
                                   const std::vector<int>& excluded, const Site& site,
                                   const FixOptions& o, const CheckOptions& check, double z_short) {
  std::vector<AnchorRange> subset;
  for (int i = 0; i < static_cast<int>(ranges.size()); ++i) {
    if (std::find(excluded.begin(), excluded.end(), i) == excluded.end()) {
      subset.push_back(ranges[i]);
    }
  }
  absl::StatusOr<Fix> fix = SolveFix(subset, o);
  if (!fix.ok()) return fix.status();
  Candidate c;
  c.fix = *std::move(fix);
  c.excluded = excluded;
  c.threshold = c.fix.dof > 0 ? ChiSquareQuantile(c.fix.dof, check.confidence) : 0;
  c.passes = c.fix.dof > 0 && c.fix.chi2 <= c.threshold;
  for (int i : excluded) {
    // Predicted minus measured: positive means the measured range is short of the fix, which
    // excess path cannot cause.
    const double r =
        (c.fix.position_m - ranges[i].anchor_m).norm() + c.fix.range_bias_m - ranges[i].range_m;
    if (r > z_short * check.range_sigma_m) c.one_sided = false;
  }
  c.outside_m = OutsideM(site, c.fix.position_m, o, check);
  return c;
}

bool Acceptable(const Candidate& c, const CheckOptions& check) {
  return c.passes && c.one_sided && c.outside_m <= check.site_margin_m;
}

// Calls `visit` with every `m`-subset of [0, n) in lexicographic order.
void Combinations(int n, int m, const std::function<void(const std::vector<int>&)>& visit) {
  std::vector<int> idx(m);
  for (int k = 0; k < m; ++k) idx[k] = k;
  while (true) {
    visit(idx);
    int k = m - 1;
    while (k >= 0 && idx[k] == n - m + k) --k;
    if (k < 0) return;
    ++idx[k];
    for (int j = k + 1; j < m; ++j) idx[j] = idx[j - 1] + 1;
  }
}

double Binomial(int n, int m) {
  double b = 1;
  for (int k = 1; k <= m; ++k) b = b * (n - m + k) / k;
  return b;
}

CheckedFix Finish(const std::vector<AnchorRange>& ranges, const Candidate& c, FixQuality q,
                  std::vector<std::string> reasons) {
  CheckedFix out;
  out.fix = c.fix;
  out.quality = q;
  for (int i : c.excluded) {
    out.excluded_anchors.push_back(ranges[i].anchor_id);
    const double longer =
        ranges[i].range_m - (c.fix.position_m - ranges[i].anchor_m).norm() - c.fix.range_bias_m;
    reasons.push_back(absl::StrFormat("%s excluded: range %.3f m longer than the fix",
                                      ranges[i].anchor_id, longer));
  }
  std::sort(out.excluded_anchors.begin(), out.excluded_anchors.end());
  out.reasons = std::move(reasons);
  return out;
}

}  // namespace

std::string FixQualityName(FixQuality quality) {
  switch (quality) {
    case FixQuality::kGood:
      return "good";
    case FixQuality::kSuspect:
      return "suspect";
    case FixQuality::kOutsideSite:
      return "outside_site";
  }
  return "unknown";
}

double ChiSquareQuantile(int dof, double confidence) {
  const double k = dof, z = NormalQuantile(confidence);
  const double a = 2.0 / (9.0 * k);
  return k * std::pow(1 - a + z * std::sqrt(a), 3);
}

Site MakeSite(const std::vector<Eigen::Vector3d>& anchors_m) {
  Site site;
  if (anchors_m.empty()) return site;
  site.min_m = site.max_m = anchors_m.front();
  for (const Eigen::Vector3d& a : anchors_m) {
    site.min_m = site.min_m.cwiseMin(a);
    site.max_m = site.max_m.cwiseMax(a);
  }
  return site;
}

FixOptions ModeFor(const Site& site, const TagHeight& height, const CheckOptions& check) {
  FixOptions o;
  o.range_sigma_m = check.enabled ? check.range_sigma_m : 0;
  const double span = site.z_span_m();
  const bool constrained = span < check.planar_span_m;
  const bool prior_wanted = constrained || span < check.prior_max_span_m || height.per_tag;
  if (prior_wanted && height.sigma_m > 0 && check.enabled) {
    o.dimensions = Dimensions::k3D;
    o.height_prior = HeightPrior{height.height_m, height.sigma_m};
  } else if (constrained || (height.per_tag && check.enabled)) {
    o.dimensions = Dimensions::k2D;
    o.tag_height_m = height.height_m;
    o.tag_height_sigma_m = height.sigma_m;
  } else {
    o.dimensions = Dimensions::k3D;
  }
  return o;
}

absl::StatusOr<CheckedFix> SolveCheckedFix(const std::vector<AnchorRange>& ranges, const Site& site,
                                           const FixOptions& options, const CheckOptions& check) {
  if (!check.enabled) {
    UWB_ASSIGN_OR_RETURN(Fix fix, SolveFix(ranges, options));
    CheckedFix out;
    out.fix = std::move(fix);
    return out;
  }
  FixOptions o = options;
  o.range_sigma_m = check.range_sigma_m;
  const double z_short = NormalQuantile(check.confidence);
  const int n = static_cast<int>(ranges.size());
  absl::StatusOr<Candidate> full = Evaluate(ranges, {}, site, o, check, z_short);
  if (!full.ok()) return full.status();
  if (Acceptable(*full, check)) return Finish(ranges, *full, FixQuality::kGood, {});

  Candidate fallback = *full;  // the lowest chi2 per degree of freedom seen
  auto better_fallback = [&](const Candidate& c) {
    return c.outside_m <= check.site_margin_m &&
           (fallback.outside_m > check.site_margin_m ||
            c.fix.chi2 / c.fix.dof < fallback.fix.chi2 / fallback.fix.dof);
  };
  std::vector<int> previous_best;  // the greedy search extends this
  const int spare = n + PriorRows(o) - UnknownsOf(o) - check.min_dof;
  for (int m = 1; m <= std::min(check.max_excluded, spare); ++m) {
    std::optional<Candidate> level_best, level_any;
    std::vector<Candidate> acceptable;
    auto consider = [&](const std::vector<int>& excluded) {
      absl::StatusOr<Candidate> c = Evaluate(ranges, excluded, site, o, check, z_short);
      if (!c.ok()) return;  // e.g. the rest collinear: not a candidate
      if (better_fallback(*c)) fallback = *c;
      if (!level_any || c->fix.chi2 < level_any->fix.chi2) level_any = *c;
      if (!Acceptable(*c, check)) return;
      acceptable.push_back(*c);
      if (!level_best || c->fix.chi2 < level_best->fix.chi2) level_best = *c;
    };
    if (Binomial(n, m) <= check.max_subsets) {
      Combinations(n, m, consider);
    } else {
      for (int i = 0; i < n; ++i) {
        if (std::find(previous_best.begin(), previous_best.end(), i) != previous_best.end()) {
          continue;
        }
        std::vector<int> excluded = previous_best;
        excluded.push_back(i);
        std::sort(excluded.begin(), excluded.end());
        consider(excluded);
      }
    }
    if (level_best) {
      // Another subset that fits as well but puts the tag elsewhere: which ranges are NLOS is
      // not identifiable from these ranges, so neither fix is good.
      const double ambiguous_beyond_m =
          check.ambiguity_sigmas * level_best->fix.horizontal_sigma_m + check.ambiguity_floor_m;
      for (const Candidate& c : acceptable) {
        const double apart = (c.fix.position_m - level_best->fix.position_m).norm();
        if (apart > ambiguous_beyond_m) {
          return Finish(ranges, *level_best, FixQuality::kSuspect,
                        {absl::StrFormat("ambiguous: another anchor subset fits as well %.2f m "
                                         "away",
                                         apart)});
        }
      }
      // One anchor more excluded (still redundant): a subset that fits there far from this fix
      // means the NLOS ranges may be the ones kept, e.g. four of eight long ranges that a
      // three-anchor exclusion fits by moving the tag. (Beyond max_subsets, as with many
      // anchors, the test is not made: there a wrong subset has far more ranges to fit.)
      const int deeper = m + 1;
      if (n + PriorRows(o) - UnknownsOf(o) - deeper >= 1 &&
          Binomial(n, deeper) <= check.max_subsets) {
        std::optional<double> far;
        Combinations(n, deeper, [&](const std::vector<int>& excluded) {
          if (far) return;
          absl::StatusOr<Candidate> c = Evaluate(ranges, excluded, site, o, check, z_short);
          if (!c.ok() || !Acceptable(*c, check)) return;
          const double apart = (c->fix.position_m - level_best->fix.position_m).norm();
          if (apart > ambiguous_beyond_m) far = apart;
        });
        if (far) {
          return Finish(ranges, *level_best, FixQuality::kSuspect,
                        {absl::StrFormat("ambiguous: excluding one anchor more fits as well %.2f m "
                                         "away",
                                         *far)});
        }
      }
      return Finish(ranges, *level_best, FixQuality::kGood, {});
    }
    if (!level_any) break;
    previous_best = level_any->excluded;
  }
  std::vector<std::string> reasons;
  FixQuality quality = FixQuality::kSuspect;
  if (fallback.outside_m > check.site_margin_m) {
    quality = FixQuality::kOutsideSite;
    reasons.push_back(absl::StrFormat("%.2f m outside the anchors' box (margin %.2f m)",
                                      fallback.outside_m, check.site_margin_m));
  }
  if (!fallback.passes) {
    reasons.push_back(absl::StrFormat(
        "residual chi2 %.1f > %.1f (%d dof, range sigma %.3f m) with %s", fallback.fix.chi2,
        fallback.threshold, fallback.fix.dof, check.range_sigma_m,
        spare >= 1 ? "every anchor subset tried" : "no anchor to spare"));
  }
  if (!fallback.one_sided) reasons.push_back("an excluded range is shorter than the fix");
  return Finish(ranges, fallback, quality, std::move(reasons));
}

}  // namespace uwb::positioning
