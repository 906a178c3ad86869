// The calibration engine against the simulator's ground truth, as tables for people:
//  1. the paper's jig (4 devices, 2 m, 900 samples per pair, +-20 ppm, asymmetric replies):
//     Table 1 (mean pair error by method) for the first seed, then per seed the worst |mean
//     pair error| and the delay error RMS of each method;
//  2. the acceptance site (20 surveyed anchors, 30-300 samples per pair, 10 % NLOS): per seed
//     the delay error RMS of each method and best / paper.
// Usage: calibration_eval [--seeds N] [--model mixture|mestimator] [--tuning C]
//                         [--loss cauchy|huber]  (tuning and loss: the M-estimator's)
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "server/core/calibration/report.h"
#include "tests/calibration/sim_fixture.h"

namespace uwb::calibration {
namespace {

std::vector<CalibrationResult> RunAll(const CalibrationDataset& dataset,
                                      const CalibrationOptions& options) {
  std::vector<CalibrationResult> out;
  for (Method m : AllMethods()) {
    absl::StatusOr<CalibrationResult> r = Calibrate(dataset, m, options);
    if (!r.ok()) {
      std::fprintf(stderr, "%s: %s\n", MethodName(m).c_str(), r.status().ToString().c_str());
      std::exit(1);
    }
    out.push_back(*std::move(r));
  }
  return out;
}

int Main(int argc, char** argv) {
  int seeds = 5;
  CalibrationOptions options;
  for (int k = 1; k + 1 < argc; k += 2) {
    const std::string flag = argv[k], value = argv[k + 1];
    if (flag == "--seeds")
      seeds = std::atoi(value.c_str());
    else if (flag == "--tuning")
      options.robust.tuning = std::atof(value.c_str());
    else if (flag == "--model")
      options.robust.model =
          value == "mestimator" ? RobustParams::Model::kMEstimator : RobustParams::Model::kMixture;
    else if (flag == "--loss")
      options.robust.loss =
          value == "huber" ? RobustParams::Loss::kHuber : RobustParams::Loss::kCauchy;
    else {
      std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  std::printf("robust loss %s, tuning %.3f\n\n",
              options.robust.loss == RobustParams::Loss::kHuber ? "huber" : "cauchy",
              options.robust.tuning);

  std::printf("== Paper jig: 4 devices, 2 m, 900 samples/pair (reference jig:2) ==\n");
  const Reference jig = *Reference::Parse("jig:2");
  for (int seed = 1; seed <= seeds; ++seed) {
    const sim::Simulation sim = sim::SimulateJig({}, {}, {}, seed);
    const std::vector<CalibrationResult> results = RunAll(simfix::FeedDataset(sim, jig), options);
    if (seed == 1) {
      std::printf("-- Table 1, seed 1 (mean error of eq. (9) per pair, metres) --\n%s\n",
                  FormatPairTable(results).c_str());
      std::printf("%s\n", FormatDeviceTable(results).c_str());
      std::printf("-- per seed: worst |mean pair error| (m) and delay error RMS (ticks) --\n");
      std::printf("%-5s", "seed");
      for (Method m : AllMethods()) std::printf(" %14s", (MethodName(m) + " max|e| m").c_str());
      for (Method m : AllMethods()) std::printf(" %12s", (MethodName(m) + " rms").c_str());
      std::printf("\n");
    }
    std::printf("%-5d", seed);
    for (const CalibrationResult& r : results) std::printf(" %14.5f", simfix::MaxAbsPairErrorM(r));
    for (const CalibrationResult& r : results) {
      std::printf(" %12.3f", simfix::DelayRmsTicks(r, sim.truth));
    }
    std::printf("\n");
  }

  std::printf("\n== Site: 20 surveyed anchors, 30-300 samples/pair, 10%% NLOS 0.1-1 m ==\n");
  std::printf("delay error RMS against the truth, ticks\n%-5s %8s", "seed", "samples");
  for (Method m : AllMethods()) std::printf(" %10s", MethodName(m).c_str());
  std::printf(" %11s %12s\n", "best/paper", "best mean se");
  double paper_sum = 0, best_sum = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    const sim::Simulation sim = simfix::AcceptanceSite(seed);
    const Reference surveyed = *Reference::Parse("surveyed", simfix::SurveyedPositions(sim.truth));
    const CalibrationDataset dataset = simfix::FeedDataset(sim, surveyed);
    const std::vector<CalibrationResult> results = RunAll(dataset, options);
    std::printf("%-5d %8lld", seed, static_cast<long long>(dataset.samples()));
    double rms[5] = {};
    for (size_t k = 0; k < results.size(); ++k) {
      rms[k] = simfix::DelayRmsTicks(results[k], sim.truth);
      std::printf(" %10.3f", rms[k]);
    }
    double se = 0;
    for (const DeviceDelay& d : results[4].devices) se += d.stderr_ticks;
    se /= static_cast<double>(results[4].devices.size());
    std::printf(" %11.3f %12.3f\n", rms[4] / rms[3], se);
    paper_sum += rms[3];
    best_sum += rms[4];
  }
  std::printf("mean over %d seeds: paper %.3f, best %.3f ticks; best / paper = %.3f\n", seeds,
              paper_sum / seeds, best_sum / seeds, best_sum / paper_sum);
  return 0;
}

}  // namespace
}  // namespace uwb::calibration

int main(int argc, char** argv) { return uwb::calibration::Main(argc, argv); }
