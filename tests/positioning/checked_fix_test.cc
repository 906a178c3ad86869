// Checked fixes: an NLOS range is excluded and named, a fix without anchors to spare or outside
// the site is flagged, and the tag-height prior gives 3D fixes from coplanar anchors at the
// Cramer-Rao bound. Exact geometry plus seeded Gaussian range noise.
#include "server/core/positioning/checked_fix.h"

#include <cmath>
#include <cstdio>
#include <random>

#include "Eigen/Dense"
#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "tests/positioning/sim_epochs.h"

namespace uwb::positioning {
namespace {

constexpr double kSigma = 0.023;

std::vector<AnchorRange> NoisyRanges(const std::vector<Eigen::Vector3d>& anchors,
                                     const Eigen::Vector3d& tag, double sigma,
                                     std::mt19937_64* rng) {
  std::normal_distribution<double> noise(0, sigma);
  std::vector<AnchorRange> out;
  for (size_t k = 0; k < anchors.size(); ++k) {
    out.push_back({"A" + std::to_string(k), anchors[k], (tag - anchors[k]).norm() + noise(*rng)});
  }
  return out;
}

std::vector<Eigen::Vector3d> Room(double z) {
  return {{0, 0, z}, {10, 0, z}, {20, 0, z}, {20, 15, z}, {10, 15, z}, {0, 15, z}};
}

FixOptions TwoD() {
  FixOptions o;
  o.dimensions = Dimensions::k2D;
  return o;
}

TEST(CheckedFixTest, AnNlosRangeIsExcludedAndNamed) {
  std::mt19937_64 rng(1);
  const Eigen::Vector3d tag(7, 6, 0);
  std::vector<AnchorRange> ranges = NoisyRanges(Room(0), tag, kSigma, &rng);
  ranges[3].range_m += 0.6;  // excess path
  const Site site = MakeSite(Room(0));
  absl::StatusOr<Fix> plain = SolveFix(ranges, TwoD());
  absl::StatusOr<CheckedFix> fix = SolveCheckedFix(ranges, site, TwoD());
  ASSERT_TRUE(plain.ok() && fix.ok());
  const double before = (plain->position_m - tag).head(2).norm();
  const double after = (fix->fix.position_m - tag).head(2).norm();
  std::printf("error without checks %.3f m, with %.3f m; excluded %s\n", before, after,
              fix->excluded_anchors.empty() ? "-" : fix->excluded_anchors[0].c_str());
  EXPECT_EQ(fix->quality, FixQuality::kGood);
  ASSERT_EQ(fix->excluded_anchors, std::vector<std::string>{"A3"});
  EXPECT_EQ(fix->fix.anchors_used, 5);
  EXPECT_LT(after, 0.06) << "expected < 0.06 m, got " << after;
  EXPECT_GT(before, after);
}

// Seed 2 of positioning_eval's 3d-nlos10 (8 anchors, 10 % of tag exchanges 0.1-1 m long) has an
// epoch with four long ranges: excluding three anchors fitted the other five 1.49 m from the tag,
// published as good. Excluding one anchor more also fits, elsewhere: that ambiguity is flagged.
TEST(CheckedFixTest, NoGoodFixIsFarOffWhenHalfTheRangesAreLong) {
  sim::SiteParams params;
  params.anchors = 8;
  params.three_d = true;
  params.anchor_samples_min = params.anchor_samples_max = 0;
  sim::RadioParams radio;
  radio.tag_nlos_fraction = 0.1;
  const sim::Simulation sim = sim::SimulateSite(params, {}, radio, 2);
  std::vector<Eigen::Vector3d> anchors;
  for (const sim::TruthDevice& d : sim.truth.devices) {
    if (d.position_m) anchors.push_back(*d.position_m);
  }
  const Site site = MakeSite(anchors);
  CheckOptions check;
  check.range_sigma_m = kSigma;
  int fixes = 0, good = 0;
  double worst = 0;
  ForEachEpoch(
      sim, [&](const std::string& tag, const std::vector<AnchorRange>& ranges, int64_t mean_ns) {
        absl::StatusOr<CheckedFix> fix =
            SolveCheckedFix(ranges, site, ModeFor(site, TagHeight{}, check), check);
        if (!fix.ok()) return;
        ++fixes;
        if (fix->quality != FixQuality::kGood) return;
        ++good;
        worst = std::max(worst, (fix->fix.position_m - *sim.truth.PositionAt(tag, mean_ns)).norm());
      });
  ASSERT_GT(fixes, 500);
  EXPECT_LT(worst, 1.0) << "before: 1.49 m";
  EXPECT_GT(good, 0.8 * fixes) << "flagging is for the ambiguous few";
}

TEST(CheckedFixTest, FailingWithoutSpareAnchorsIsSuspect) {
  std::mt19937_64 rng(2);
  const std::vector<Eigen::Vector3d> anchors = {{0, 0, 0}, {20, 0, 0}, {20, 15, 0}, {0, 15, 0}};
  std::vector<AnchorRange> ranges = NoisyRanges(anchors, {8, 5, 0}, kSigma, &rng);
  ranges[0].range_m += 0.8;
  absl::StatusOr<CheckedFix> fix = SolveCheckedFix(ranges, MakeSite(anchors), TwoD());
  ASSERT_TRUE(fix.ok());
  EXPECT_EQ(fix->quality, FixQuality::kSuspect) << FixQualityName(fix->quality);
  ASSERT_FALSE(fix->reasons.empty());
  std::printf("reason: %s\n", fix->reasons[0].c_str());
}

TEST(CheckedFixTest, AFixOutsideTheSiteIsFlagged) {
  std::mt19937_64 rng(3);
  const Eigen::Vector3d tag(26, 7, 0);  // 6 m beyond the anchors
  const std::vector<AnchorRange> ranges = NoisyRanges(Room(0), tag, kSigma, &rng);
  absl::StatusOr<CheckedFix> fix = SolveCheckedFix(ranges, MakeSite(Room(0)), TwoD());
  ASSERT_TRUE(fix.ok());
  EXPECT_EQ(fix->quality, FixQuality::kOutsideSite) << FixQualityName(fix->quality);
}

TEST(CheckedFixTest, ModeFollowsTheAnchorsHeightSpan) {
  const CheckOptions check;
  const Site flat = MakeSite(Room(2.5));
  EXPECT_EQ(ModeFor(flat, {1.0, 0, false}, check).dimensions, Dimensions::k2D);
  EXPECT_EQ(ModeFor(flat, {1.0, 0, false}, check).tag_height_m, 1.0);
  const FixOptions prior = ModeFor(flat, {1.0, 0.05, false}, check);
  EXPECT_EQ(prior.dimensions, Dimensions::k3D);
  ASSERT_TRUE(prior.height_prior.has_value());
  const Site tall = MakeSite({{0, 0, 0.3}, {20, 0, 2.7}, {20, 15, 0.3}, {0, 15, 2.7}});
  EXPECT_FALSE(ModeFor(tall, {1.0, 0.05, false}, check).height_prior.has_value());
  EXPECT_TRUE(ModeFor(tall, {1.0, 0.05, true}, check).height_prior.has_value());
}

// Item 3 of issue 10: anchors at 2.5 m, tags at 1 m. The tag height as a prior (1 +- 0.05 m)
// gives horizontal RMSE within 10 % of the bound, z near 1 m and a vertical sigma.
TEST(CheckedFixTest, CoplanarAnchorsWithAHeightPriorReachTheBound) {
  std::mt19937_64 rng(4);
  const std::vector<Eigen::Vector3d> anchors = Room(2.5);
  const Site site = MakeSite(anchors);
  const CheckOptions check;
  const FixOptions o = ModeFor(site, {1.0, 0.05, false}, check);
  std::uniform_real_distribution<double> x(1, 19), y(1, 14);
  double sq = 0, crlb = 0, z_sq = 0, vsigma = 0;
  const int trials = 2000;
  for (int t = 0; t < trials; ++t) {
    const Eigen::Vector3d tag(x(rng), y(rng), 1.0);
    absl::StatusOr<CheckedFix> fix =
        SolveCheckedFix(NoisyRanges(anchors, tag, kSigma, &rng), site, o, check);
    ASSERT_TRUE(fix.ok()) << fix.status();
    sq += (fix->fix.position_m - tag).head(2).squaredNorm();
    z_sq += std::pow(fix->fix.position_m.z() - tag.z(), 2);
    vsigma += fix->fix.vertical_sigma_m / trials;
    Eigen::Matrix3d f = Eigen::Matrix3d::Zero();
    for (const Eigen::Vector3d& a : anchors) {
      const Eigen::Vector3d u = (tag - a).normalized();
      f += u * u.transpose() / (kSigma * kSigma);
    }
    f(2, 2) += 1 / (0.05 * 0.05);
    const Eigen::Matrix3d c = f.inverse();
    crlb += c(0, 0) + c(1, 1);
  }
  const double rmse = std::sqrt(sq / trials), bound = std::sqrt(crlb / trials);
  const double z_rmse = std::sqrt(z_sq / trials);
  std::printf(
      "horizontal RMSE %.4f m, CRLB %.4f m, ratio %.3f (expected <= 1.1); z RMSE %.4f m, "
      "mean vertical sigma %.4f m\n",
      rmse, bound, rmse / bound, z_rmse, vsigma);
  EXPECT_LE(rmse / bound, 1.1) << "RMSE " << rmse << " m vs CRLB " << bound << " m";
  EXPECT_LT(z_rmse, 0.05);
  // Reported, and not optimistic: the covariance at each fix vs the error over all.
  EXPECT_GT(vsigma, 0.8 * z_rmse);
  EXPECT_LT(vsigma, 2.0 * z_rmse);
}

}  // namespace
}  // namespace uwb::positioning
