// Calibrate(): the acceptance criteria on the simulator (paper jig; surveyed NLOS site), the
// refusal of unobservable graphs, sparse pairs, device selection, progress and cancellation.
#include <atomic>
#include <cmath>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/core/calibration/calibration.h"
#include "tests/calibration/sim_fixture.h"

namespace uwb::calibration {
namespace {

using ::testing::HasSubstr;

CalibrationResult Solve(const CalibrationDataset& data, Method method,
                        const CalibrationOptions& options = {}) {
  absl::StatusOr<CalibrationResult> r = Calibrate(data, method, options);
  EXPECT_TRUE(r.ok()) << MethodName(method) << ": " << r.status();
  return r.ok() ? *std::move(r) : CalibrationResult{};
}

TEST(CalibrateTest, PaperJigAcceptance) {
  const Reference jig = *Reference::Parse("jig:2");
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    SCOPED_TRACE(::testing::Message() << "seed " << seed);
    const sim::Simulation sim = sim::SimulateJig({}, {}, {}, seed);
    const CalibrationDataset data = simfix::FeedDataset(sim, jig);
    const CalibrationResult none = Solve(data, Method::kNone);
    const CalibrationResult official = Solve(data, Method::kOfficial);
    const CalibrationResult paper = Solve(data, Method::kPaper);
    const CalibrationResult best = Solve(data, Method::kBest);
    ASSERT_EQ(none.pairs.size(), 6u);
    for (const PairReport& p : none.pairs) {
      EXPECT_NEAR(p.mean_error_after_m, 154.2, 0.6) << p.initiator << "->" << p.responder;
      EXPECT_EQ(p.samples, 900);
    }
    for (const CalibrationResult* r : {&paper, &best}) {
      for (const PairReport& p : r->pairs) {
        EXPECT_LE(std::abs(p.mean_error_after_m), 0.003)
            << MethodName(r->method) << " " << p.initiator << "->" << p.responder
            << ": |mean error| " << p.mean_error_after_m << " m, expected <= 0.003";
      }
    }
    // Official: SDS-TWR's drift bias cannot be absorbed by per-device delays.
    const double official_worst = simfix::MaxAbsPairErrorM(official);
    EXPECT_GT(official_worst, 0.01) << "official worst |mean| " << official_worst << " m";
    EXPECT_GT(official_worst, 5 * simfix::MaxAbsPairErrorM(best));
  }
}

TEST(CalibrateTest, SurveyedNlosSiteAcceptanceBestBeatsPaper) {
  double paper_sum = 0, best_sum = 0;
  const int seeds = 5;
  for (int seed = 1; seed <= seeds; ++seed) {
    const sim::Simulation sim = simfix::AcceptanceSite(seed);
    const CalibrationDataset data = simfix::FeedDataset(
        sim, *Reference::Parse("surveyed", simfix::SurveyedPositions(sim.truth)));
    const CalibrationResult paper = Solve(data, Method::kPaper);
    const CalibrationResult best = Solve(data, Method::kBest);
    ASSERT_EQ(best.devices.size(), 20u);
    EXPECT_EQ(best.pairs.size(), 190u);
    paper_sum += simfix::DelayRmsTicks(paper, sim.truth);
    best_sum += simfix::DelayRmsTicks(best, sim.truth);
  }
  const double paper_rms = paper_sum / seeds, best_rms = best_sum / seeds;
  EXPECT_LE(best_rms, 0.8 * paper_rms) << "best " << best_rms << " vs paper " << paper_rms;
  EXPECT_LE(best_rms, 1.0) << "best delay RMS " << best_rms << " ticks, expected <= 1";
}

// A jig simulation keeping only the anchor-tag pairs (and optionally more).
CalibrationDataset AnchorTagOnly(int anchors, int tags) {
  sim::JigParams jig;
  jig.devices = anchors + tags;
  jig.samples_per_pair = 40;
  const sim::Simulation sim = sim::SimulateJig(jig, {}, {}, 4);
  CalibrationDataset data;
  auto is_tag = [&](const std::string& id) {
    return id == "T0" || std::stoi(id.substr(1)) >= anchors;
  };
  for (const RangingSample& s : sim.samples) {
    if (is_tag(s.initiator) == is_tag(s.responder)) continue;
    data.Add(s.initiator, s.responder, ComputeIntervals(s.timestamps), 2.0);
  }
  return data;
}

TEST(CalibrateTest, BipartiteGraphIsRefusedByEveryEstimatingMethod) {
  const CalibrationDataset data = AnchorTagOnly(3, 2);  // A0..A2 anchors; A3, T0 "tags"
  for (Method m : {Method::kOfficial, Method::kPaper, Method::kBest}) {
    const absl::StatusOr<CalibrationResult> r = Calibrate(data, m);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition) << MethodName(m);
    EXPECT_THAT(std::string(r.status().message()),
                HasSubstr("only join {A0,A1,A2} with {A3,T0} (a bipartite graph)"));
    EXPECT_THAT(std::string(r.status().message()), HasSubstr("to close an odd cycle"));
  }
  // Methods that estimate nothing still report.
  EXPECT_TRUE(Calibrate(data, Method::kRough).ok());
}

TEST(CalibrateTest, DisconnectedGraphIsRefused) {
  sim::JigParams jig;
  jig.devices = 4;
  jig.samples_per_pair = 40;
  const sim::Simulation sim = sim::SimulateJig(jig, {}, {}, 5);
  CalibrationDataset data;
  for (const RangingSample& s : sim.samples) {
    if (s.initiator == "T0" || s.responder == "T0") continue;  // T0 never ranged
    data.Add(s.initiator, s.responder, ComputeIntervals(s.timestamps), 2.0);
  }
  // A separate pair B0-B1 ranged far from the rest.
  for (const RangingSample& s : sim.samples) {
    if (s.initiator == "A0" && s.responder == "A1") {
      data.Add("B0", "B1", ComputeIntervals(s.timestamps), 2.0);
    }
  }
  CalibrationOptions options;
  options.devices = {"A0", "A1", "A2", "B0", "B1"};
  const absl::StatusOr<CalibrationResult> r = Calibrate(data, Method::kBest, options);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(r.status().message()),
              HasSubstr("{B0,B1} is not connected to {A0,A1,A2}: range any of B0,B1 with any "
                        "of A0,A1,A2"));
  options.devices.push_back("T0");
  EXPECT_THAT(std::string(Calibrate(data, Method::kBest, options).status().message()),
              HasSubstr("device 'T0' has no valid referenced sample"));
  options.devices = {"A0", "A1", "A2"};
  EXPECT_TRUE(Calibrate(data, Method::kBest, options).ok());
}

TEST(CalibrateTest, SparsePairsAreExcludedAndReported) {
  sim::JigParams jig;
  jig.devices = 4;
  jig.samples_per_pair = 40;
  const sim::Simulation sim = sim::SimulateJig(jig, {}, {}, 6);
  CalibrationDataset data;
  int t0_samples = 0;
  for (const RangingSample& s : sim.samples) {
    const bool t0 = s.initiator == "T0" || s.responder == "T0";
    if (t0 && ++t0_samples > 30) continue;  // 30 for A0-T0, none for the others
    data.Add(s.initiator, s.responder, ComputeIntervals(s.timestamps), 2.0);
  }
  CalibrationOptions options;
  options.min_samples_per_pair = 31;
  absl::StatusOr<CalibrationResult> r = Calibrate(data, Method::kBest, options);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(r.status().message()), HasSubstr("T0 has no usable pair"));
  EXPECT_THAT(std::string(r.status().message()), HasSubstr("A0->T0 has only 30"));
  options.devices = {"A0", "A1", "A2"};
  r = Calibrate(data, Method::kBest, options);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->excluded_pairs.size(), 1u);
  EXPECT_EQ(r->excluded_pairs[0].samples, 30);
  EXPECT_EQ(r->pairs.size(), 3u);
}

TEST(CalibrateTest, ProgressIsReportedAndCancellationStops) {
  const sim::Simulation sim = sim::SimulateJig({.samples_per_pair = 100}, {}, {}, 7);
  const CalibrationDataset data = simfix::FeedDataset(sim, *Reference::Parse("jig:2"));
  for (Method m : {Method::kOfficial, Method::kPaper, Method::kBest}) {
    int calls = 0;
    int64_t last_done = -1;
    CalibrationOptions options;
    options.progress = [&](const Progress& p) {
      ++calls;
      EXPECT_LE(p.done, p.total) << p.stage;
      last_done = p.done;
    };
    ASSERT_TRUE(Calibrate(data, m, options).ok());
    EXPECT_GT(calls, 2) << MethodName(m);
    EXPECT_EQ(last_done, 1) << "the last report is the finished report stage";

    std::atomic<bool> cancel{false};
    options.cancel = &cancel;
    options.progress = [&](const Progress&) { cancel = true; };  // cancel at the first report
    EXPECT_EQ(Calibrate(data, m, options).status().code(), absl::StatusCode::kCancelled)
        << MethodName(m);
  }
}

TEST(CalibrateTest, MethodNamesAndDelayUnits) {
  for (Method m : AllMethods()) EXPECT_EQ(*ParseMethod(MethodName(m)), m);
  EXPECT_EQ(ParseMethod("pso").status().code(), absl::StatusCode::kInvalidArgument);
  const sim::Simulation sim = sim::SimulateJig({.samples_per_pair = 50}, {}, {}, 8);
  const CalibrationResult rough =
      Solve(simfix::FeedDataset(sim, *Reference::Parse("jig:2")), Method::kRough);
  ASSERT_EQ(rough.devices.size(), 4u);
  EXPECT_EQ(rough.devices[0].delay_ticks, 32872);
  EXPECT_NEAR(rough.devices[0].delay_ns, 32872 * 15.65e-3, 0.01);
  EXPECT_TRUE(std::isnan(rough.devices[0].stderr_ticks));
}

}  // namespace
}  // namespace uwb::calibration
