#include "server/core/positioning/trilateration.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <random>

#include "Eigen/Dense"
#include "absl/strings/str_cat.h"
#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "server/core/dw1000_time.h"

namespace uwb::positioning {
namespace {

// Six anchors on the walls of a 20 x 15 x 3 m room at alternating heights.
std::vector<Eigen::Vector3d> Anchors() {
  return {{0, 0, 2.7}, {10, 0, 0.3}, {20, 0, 2.7}, {20, 15, 0.3}, {10, 15, 2.7}, {0, 15, 0.3}};
}

std::vector<AnchorRange> Ranges(const std::vector<Eigen::Vector3d>& anchors,
                                const Eigen::Vector3d& tag, double sigma_m = 0,
                                std::mt19937_64* rng = nullptr) {
  std::normal_distribution<double> noise(0, sigma_m);
  std::vector<AnchorRange> out;
  for (size_t k = 0; k < anchors.size(); ++k) {
    const double r = (tag - anchors[k]).norm() + (rng ? noise(*rng) : 0.0);
    out.push_back({absl::StrCat("A", k), anchors[k], r});
  }
  return out;
}

TEST(TrilaterationTest, ExactRangesGiveTheExactPosition3D) {
  const Eigen::Vector3d tag(7.3, 4.1, 1.2);
  const std::vector<AnchorRange> ranges = Ranges(Anchors(), tag);
  absl::StatusOr<Eigen::Vector3d> linear = LinearFix(ranges);
  ASSERT_TRUE(linear.ok()) << linear.status();
  EXPECT_LT((*linear - tag).norm(), 1e-9);
  absl::StatusOr<Fix> fix = SolveFix(ranges);
  ASSERT_TRUE(fix.ok()) << fix.status();
  EXPECT_LT((fix->position_m - tag).norm(), 1e-9);
  EXPECT_LT(fix->residual_rms_m, 1e-9);
  EXPECT_EQ(fix->anchors_used, 6);
  EXPECT_GT(fix->dop, 0.5);
  EXPECT_LT(fix->dop, 5.0);
}

TEST(TrilaterationTest, TwoDimensionsAtAKnownTagHeight) {
  const Eigen::Vector3d tag(12.5, 9.0, 1.0);
  FixOptions options;
  options.dimensions = Dimensions::k2D;
  options.tag_height_m = 1.0;
  absl::StatusOr<Fix> fix = SolveFix(Ranges(Anchors(), tag), options);
  ASSERT_TRUE(fix.ok()) << fix.status();
  EXPECT_LT((fix->position_m - tag).norm(), 1e-9);
  EXPECT_EQ(fix->position_m.z(), 1.0);
}

TEST(TrilaterationTest, AnUncalibratedTagsRangeBiasIsSolvedWithThePosition) {
  // A tag whose total delay is 60 ticks off adds c x 30 ticks = 14 cm to every range.
  const Eigen::Vector3d tag(13.0, 6.0, 1.1);
  std::vector<AnchorRange> ranges = Ranges(Anchors(), tag);
  for (AnchorRange& r : ranges) r.range_m += 0.14;
  absl::StatusOr<Fix> plain = SolveFix(ranges);
  FixOptions with_bias;
  with_bias.estimate_range_bias = true;
  absl::StatusOr<Fix> biased = SolveFix(ranges, with_bias);
  ASSERT_TRUE(plain.ok() && biased.ok());
  EXPECT_GT((plain->position_m - tag).norm(), 0.05) << "a common bias moves the plain fix";
  EXPECT_LT((biased->position_m - tag).norm(), 1e-6);
  EXPECT_NEAR(biased->range_bias_m, 0.14, 1e-6);
  EXPECT_LT(biased->residual_rms_m, 1e-6);
  ranges.resize(4);
  EXPECT_NE(SolveFix(ranges, with_bias).status().message().find("with a range bias needs"),
            std::string::npos);
}

TEST(TrilaterationTest, TooFewOrDegenerateAnchorsAreRefused) {
  const Eigen::Vector3d tag(5, 5, 1);
  std::vector<AnchorRange> three = Ranges({{0, 0, 0}, {10, 0, 3}, {0, 10, 0}}, tag);
  absl::Status s = SolveFix(three).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(s.message().find("at least 4 anchors"), std::string::npos) << s;

  FixOptions flat;
  flat.dimensions = Dimensions::k2D;
  s = SolveFix(Ranges({{0, 0, 0}, {5, 0, 0}, {10, 0, 0}}, tag), flat).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(s.message().find("A0,A1,A2 are collinear"), std::string::npos) << s;

  s = SolveFix(Ranges({{0, 0, 2}, {10, 0, 2}, {0, 10, 2}, {10, 10, 2}}, tag)).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(s.message().find("coplanar"), std::string::npos) << s;
  EXPECT_NE(s.message().find("2D"), std::string::npos) << s;

  std::vector<AnchorRange> bad = Ranges(Anchors(), tag);
  bad[2].range_m = std::nan("");
  EXPECT_EQ(SolveFix(bad).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(TrilaterationTest, RefinementBeatsTheLinearFixAndMatchesItsDop) {
  // 3 cm range noise, 2000 fixes: the LM fix is the ML estimate; its RMS error should be near
  // DOP x sigma and below the paper's linear least squares.
  std::mt19937_64 rng(3);
  const Eigen::Vector3d tag(4.0, 11.0, 1.5);
  const double sigma = 0.03;
  double linear_sq = 0, refined_sq = 0, dop = 0;
  const int trials = 2000;
  for (int t = 0; t < trials; ++t) {
    const std::vector<AnchorRange> ranges = Ranges(Anchors(), tag, sigma, &rng);
    linear_sq += (*LinearFix(ranges) - tag).squaredNorm();
    absl::StatusOr<Fix> fix = SolveFix(ranges);
    ASSERT_TRUE(fix.ok());
    refined_sq += (fix->position_m - tag).squaredNorm();
    dop = fix->dop;
  }
  const double linear_rms = std::sqrt(linear_sq / trials);
  const double refined_rms = std::sqrt(refined_sq / trials);
  std::printf("linear RMS %.4f m, refined RMS %.4f m, DOP x sigma %.4f m\n", linear_rms,
              refined_rms, dop * sigma);
  EXPECT_LT(refined_rms, linear_rms) << "refined " << refined_rms << " m, linear " << linear_rms;
  EXPECT_NEAR(refined_rms / (dop * sigma), 1.0, 0.15)
      << "refined RMS " << refined_rms << " m vs DOP x sigma " << dop * sigma << " m";
}

TEST(TrilaterationTest, SimulatedSiteWithTrueDelaysPositionsTagsWithinCentimetres) {
  // The simulator's tags ranging with 8 anchors; ranges through eq. (9) with the true delays.
  sim::SiteParams site;
  site.anchors = 8;
  site.tags = 2;
  site.three_d = true;
  site.anchor_samples_min = site.anchor_samples_max = 0;
  site.duration_s = 10;
  const sim::Simulation simulation = sim::SimulateSite(site, {}, {}, 11);
  const sim::Truth& truth = simulation.truth;
  // One epoch = a tag's consecutive exchanges with every anchor.
  std::map<std::string, std::vector<AnchorRange>> epoch;
  std::map<std::string, int64_t> epoch_time;
  std::vector<double> errors;
  auto flush = [&](const std::string& tag) {
    if (epoch[tag].size() >= 4) {
      absl::StatusOr<Fix> fix = SolveFix(epoch[tag]);
      ASSERT_TRUE(fix.ok()) << fix.status();
      errors.push_back((fix->position_m - *truth.PositionAt(tag, epoch_time[tag])).norm());
    }
    epoch[tag].clear();
  };
  for (const RangingSample& s : simulation.samples) {
    const sim::TruthDevice* tag = truth.Find(s.initiator);
    const sim::TruthDevice* anchor = truth.Find(s.responder);
    if (!epoch[s.initiator].empty() && *s.time_ns - epoch_time[s.initiator] > 50'000'000) {
      flush(s.initiator);
    }
    if (epoch[s.initiator].empty()) epoch_time[s.initiator] = *s.time_ns;
    const double tof = DelayCorrectedAdsTofTicks(ComputeIntervals(s.timestamps),
                                                 tag->delay_ticks + anchor->delay_ticks);
    epoch[s.initiator].push_back({anchor->id, *anchor->position_m, TicksToMeters(tof)});
  }
  for (const char* tag : {"T0", "T1"}) flush(tag);
  ASSERT_GT(errors.size(), 150u);
  std::sort(errors.begin(), errors.end());
  const double median = errors[errors.size() / 2];
  const double p95 = errors[errors.size() * 95 / 100];
  std::printf("%zu fixes: median 3D error %.4f m, p95 %.4f m\n", errors.size(), median, p95);
  EXPECT_LT(median, 0.06) << "median 3D error " << median << " m";
  EXPECT_LT(p95, 0.15) << "95th percentile " << p95 << " m";
}

}  // namespace
}  // namespace uwb::positioning
