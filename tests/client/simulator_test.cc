// The simulator against its own ground truth: what it claims to have simulated is what the
// ranging core measures back.
#include <cmath>
#include <filesystem>
#include <map>

#include "Eigen/Dense"
#include "client/sim/evaluate.h"
#include "client/sim/scenario.h"
#include "client/sim/truth_io.h"
#include "gtest/gtest.h"
#include "server/core/dw1000_time.h"

namespace uwb::sim {
namespace {

Simulation PaperJig(uint64_t seed) {
  return SimulateJig(JigParams{}, FleetParams{}, RadioParams{}, seed);
}

TEST(SimulatorTest, SameSeedSameSamplesOtherSeedOthers) {
  JigParams small{.devices = 3, .distance_m = 2, .samples_per_pair = 20};
  const Simulation a = SimulateJig(small, {}, {}, 5);
  const Simulation b = SimulateJig(small, {}, {}, 5);
  const Simulation c = SimulateJig(small, {}, {}, 6);
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_NE(a.samples, c.samples);
  EXPECT_EQ(a.truth.devices[0].delay_ticks, b.truth.devices[0].delay_ticks);
}

TEST(SimulatorTest, PaperJigReproducesTableOneNoColumnAndTrueDelaysGiveMillimetres) {
  const Simulation sim = PaperJig(1);
  ASSERT_EQ(sim.samples.size(), 6u * 900u);
  absl::StatusOr<std::vector<PairEvaluation>> pairs = EvaluateAgainstTruth(sim.samples, sim.truth);
  ASSERT_TRUE(pairs.ok()) << pairs.status();
  ASSERT_EQ(pairs->size(), 6u);
  for (const PairEvaluation& p : *pairs) {
    SCOPED_TRACE(p.initiator + "->" + p.responder);
    EXPECT_EQ(p.samples, 900);
    EXPECT_EQ(p.rejected, 0);
    // The paper's Table 1 "No" column: 154.17 .. 154.27 m.
    EXPECT_NEAR(p.uncalibrated_mean_error_m, 154.2, 0.6);
    EXPECT_LT(std::abs(p.ads_true_delay_mean_error_m), 0.003);
    // RX noise of 8 ticks gives a ranging sigma of about 2.3 cm.
    EXPECT_NEAR(p.ads_true_delay_std_m, 0.023, 0.005);
  }
}

TEST(SimulatorTest, ClocksWrapInsideExchanges) {
  const Simulation sim = PaperJig(1);
  int wrapped = 0;
  for (const RangingSample& s : sim.samples) {
    const DsTwrTimestamps& t = s.timestamps;
    if (t.final_tx < t.poll_tx || t.final_rx < t.poll_rx) ++wrapped;
  }
  // 54 s of exchanges of ~1 ms on counters wrapping every 17.2 s: a handful wrap inside.
  EXPECT_GT(wrapped, 0);
}

TEST(SimulatorTest, IndividualDelaysRecoveredFromTheJigWithinTheNoise) {
  // Simulate -> estimate -> recover: per pair, 2 * (mean ADS ToF - true ToF) estimates
  // T_dA + T_dB; least squares over the six pairs gives each device's delay.
  const Simulation sim = PaperJig(3);
  const double tof = MetersToTicks(sim.truth.jig_distance_m);
  std::map<std::string, int> index;
  for (size_t k = 0; k < sim.truth.devices.size(); ++k) index[sim.truth.devices[k].id] = k;
  std::map<std::pair<int, int>, std::pair<double, int>> sums;
  for (const RangingSample& s : sim.samples) {
    auto& [sum, n] = sums[{index[s.initiator], index[s.responder]}];
    sum += 2 * (AdsTofTicks(ComputeIntervals(s.timestamps)) - tof);
    ++n;
  }
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(sums.size(), index.size());
  Eigen::VectorXd pair_delay(sums.size());
  int row = 0;
  for (const auto& [pair, acc] : sums) {
    m(row, pair.first) = m(row, pair.second) = 1;
    pair_delay(row++) = acc.first / acc.second;
  }
  const Eigen::VectorXd delays = m.colPivHouseholderQr().solve(pair_delay);
  for (const TruthDevice& d : sim.truth.devices) {
    // Noise: ~0.3 tick per pair mean; drift folds ppm * (ToF + T_dAB/2) ~ up to 0.7 tick in.
    EXPECT_NEAR(delays(index[d.id]), d.delay_ticks, 1.5) << d.id;
  }
}

TEST(SimulatorTest, TruthJsonRoundTrip) {
  SiteParams site;
  site.anchors = 4;
  site.tags = 1;
  site.duration_s = 1;
  site.three_d = true;
  const Simulation sim = SimulateSite(site, {}, {}, 9);
  const std::string path = ::testing::TempDir() + "/truth_round_trip.json";
  ASSERT_TRUE(WriteTruthJson(path, sim.truth).ok());
  absl::StatusOr<Truth> back = ReadTruthJson(path);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->devices.size(), sim.truth.devices.size());
  for (size_t k = 0; k < back->devices.size(); ++k) {
    EXPECT_EQ(back->devices[k].id, sim.truth.devices[k].id);
    EXPECT_EQ(back->devices[k].is_anchor, sim.truth.devices[k].is_anchor);
    EXPECT_EQ(back->devices[k].delay_ticks, sim.truth.devices[k].delay_ticks);
    EXPECT_EQ(back->devices[k].physical_delay_ticks, sim.truth.devices[k].physical_delay_ticks);
    EXPECT_EQ(back->devices[k].ppm, sim.truth.devices[k].ppm);
    EXPECT_EQ(back->devices[k].position_m, sim.truth.devices[k].position_m);
  }
  ASSERT_EQ(back->trajectories.at("T0").size(), sim.truth.trajectories.at("T0").size());
  EXPECT_EQ(back->trajectories.at("T0").back().time_ns,
            sim.truth.trajectories.at("T0").back().time_ns);
  std::filesystem::remove(path);
}

TEST(SimulatorTest, SiteRangesMatchTheSurveyAndTheTagPaths) {
  SiteParams site;
  site.anchors = 6;
  site.tags = 2;
  site.duration_s = 5;
  site.three_d = true;
  const Simulation sim = SimulateSite(site, {}, {}, 4);
  absl::StatusOr<std::vector<PairEvaluation>> pairs = EvaluateAgainstTruth(sim.samples, sim.truth);
  ASSERT_TRUE(pairs.ok()) << pairs.status();
  int anchor_pairs = 0, tag_pairs = 0;
  for (const PairEvaluation& p : *pairs) {
    SCOPED_TRACE(p.initiator + "->" + p.responder);
    EXPECT_EQ(p.rejected, 0);
    // 100 samples (anchors) or ~50 (tags) at ~2.3 cm sigma, plus the ppm residual.
    EXPECT_LT(std::abs(p.ads_true_delay_mean_error_m), 0.012);
    (p.initiator[0] == 'T' ? tag_pairs : anchor_pairs)++;
  }
  EXPECT_EQ(anchor_pairs, 15);
  EXPECT_EQ(tag_pairs, 12);
  for (size_t k = 1; k < sim.samples.size(); ++k) {
    ASSERT_LE(*sim.samples[k - 1].time_ns, *sim.samples[k].time_ns) << "samples in time order";
    ASSERT_EQ(*sim.samples[k].seq, *sim.samples[k - 1].seq + 1);
  }
}

TEST(SimulatorTest, UnequalSampleCountsStayInTheirRange) {
  SiteParams site;
  site.anchors = 5;
  site.tags = 0;
  site.anchor_samples_min = 30;
  site.anchor_samples_max = 300;
  const Simulation sim = SimulateSite(site, {}, {}, 8);
  std::map<std::string, int> counts;
  for (const RangingSample& s : sim.samples) counts[s.initiator + s.responder]++;
  ASSERT_EQ(counts.size(), 10u);
  int distinct = 0, previous = -1;
  for (const auto& [pair, n] : counts) {
    EXPECT_GE(n, 30);
    EXPECT_LE(n, 300);
    distinct += n != previous;
    previous = n;
  }
  EXPECT_GT(distinct, 5);
}

TEST(SimulatorTest, NlosAddsPositiveBias) {
  JigParams jig{.devices = 3, .distance_m = 5, .samples_per_pair = 400};
  RadioParams radio;
  radio.nlos_fraction = 0.5;
  radio.nlos_min_m = 0.5;
  radio.nlos_max_m = 0.5;
  const Simulation sim = SimulateJig(jig, {}, radio, 2);
  absl::StatusOr<std::vector<PairEvaluation>> pairs = EvaluateAgainstTruth(sim.samples, sim.truth);
  ASSERT_TRUE(pairs.ok());
  for (const PairEvaluation& p : *pairs) {
    EXPECT_NEAR(p.ads_true_delay_mean_error_m, 0.25, 0.03) << p.initiator << "->" << p.responder;
  }
}

}  // namespace
}  // namespace uwb::sim
