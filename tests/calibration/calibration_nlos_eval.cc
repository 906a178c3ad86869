// The calibration engine under NLOS, against the simulator's truth (issue 10, items 7-9):
//  7. `paper` vs the exact minimiser of the same objective: a 10-device jig at 1 m with 5 % NLOS
//     and 600 samples per pair, and the acceptance site (20 anchors, 10 % NLOS); per simulation
//     seed the delay RMS of paper for job (PSO) seeds 1..5 and of the exact reference (closed-form
//     minimiser per pair + LS (14)), and the worst distance of a PSO pair sum from the exact
//     minimisers, over job seeds 1..5;
//  8. one heavily NLOS device: a 10-anchor site where A3's exchanges are 50 % NLOS (others 2 %);
//     per seed A3's error, its stderr and the worst |z| over devices, for best and paper;
//  9. honest standard errors: the acceptance site at 0, 5, 10, 20 % NLOS; per method the std of
//     z = (estimate - truth) / stderr per seed, pooled, its mean and RMS (a shift common to
//     every device hides from the std, not from the RMS), and the count of |z| > 3.
// Usage: calibration_nlos_eval [--seeds N]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "Eigen/Dense"
#include "server/core/calibration/paper_method.h"
#include "tests/calibration/sim_fixture.h"

namespace uwb::calibration {
namespace {

CalibrationResult Run(const CalibrationDataset& dataset, Method method) {
  absl::StatusOr<CalibrationResult> r = Calibrate(dataset, method);
  if (!r.ok()) {
    std::fprintf(stderr, "%s: %s\n", MethodName(method).c_str(), r.status().ToString().c_str());
    std::exit(1);
  }
  return *std::move(r);
}

// Distance of x from the interval of minimisers of `objective` (0 inside).
double GapTicks(const PairL1Objective& objective, double x) {
  const auto [lo, hi] = objective.MinimizerInterval();
  return std::max({0.0, lo - x, x - hi});
}

// The exact minimiser of (11) per pair, then least squares (14): delay RMS against the truth;
// `worst_gap` gets the largest distance of the PSO's pair sum from the exact minimisers over
// job seeds 1..5.
double ExactPaperRms(const CalibrationDataset& data, const sim::Truth& truth, double* worst_gap) {
  const std::vector<std::string>& ids = data.device_ids();
  const int m = static_cast<int>(ids.size());
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(m, m);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(m);
  *worst_gap = 0;
  const double ticks_per_m = MetersToTicks(1.0);
  for (size_t p = 0; p < data.pairs().size(); ++p) {
    const PairData& pair = data.pairs()[p];
    const PairL1Objective objective(pair, ticks_per_m);
    const double exact = objective.ClosedFormMinimizer();
    for (uint64_t job_seed = 1; job_seed <= 5; ++job_seed) {
      const PairDelayFit fit = FitPairDelayPso(objective, PsoParams{}, MixSeed(job_seed, p));
      *worst_gap = std::max(*worst_gap, GapTicks(objective, fit.pair_delay_ticks));
    }
    const int a = pair.initiator, b = pair.responder;
    h(a, a) += 1;
    h(b, b) += 1;
    h(a, b) += 1;
    h(b, a) += 1;
    g(a) += exact;
    g(b) += exact;
  }
  const Eigen::VectorXd d = h.ldlt().solve(g);
  double sum = 0;
  for (int k = 0; k < m; ++k) {
    const double e = d(k) - truth.Find(ids[k])->delay_ticks;
    sum += e * e;
  }
  return std::sqrt(sum / m);
}

void PaperVsExact(const char* name, int seeds, sim::Simulation (*make)(uint64_t),
                  const char* reference) {
  std::printf("-- %s --\n%-5s %-36s %10s %16s\n", name, "seed", "paper rms, job seeds 1..5",
              "exact rms", "max|pso-exact|");
  for (int seed = 1; seed <= seeds; ++seed) {
    const sim::Simulation sim = make(seed);
    const CalibrationDataset data = simfix::FeedDataset(
        sim, *Reference::Parse(reference, simfix::SurveyedPositions(sim.truth)));
    double gap = 0;
    const double exact = ExactPaperRms(data, sim.truth, &gap);
    std::string per_job;
    for (uint64_t job_seed = 1; job_seed <= 5; ++job_seed) {
      CalibrationOptions options;
      options.pso.seed = job_seed;
      absl::StatusOr<CalibrationResult> r = Calibrate(data, Method::kPaper, options);
      if (!r.ok()) std::exit(1);
      char buf[16];
      std::snprintf(buf, sizeof buf, "%.3f ", simfix::DelayRmsTicks(*r, sim.truth));
      per_job += buf;
    }
    std::printf("%-5d %-36s %10.3f %16.4f\n", seed, per_job.c_str(), exact, gap);
  }
}

sim::Simulation Jig10(uint64_t seed) {
  sim::JigParams jig;
  jig.devices = 10;
  jig.distance_m = 1.0;
  jig.samples_per_pair = 600;
  sim::RadioParams radio;
  radio.nlos_fraction = 0.05;
  return sim::SimulateJig(jig, {}, radio, seed);
}

sim::Simulation Site(uint64_t seed) { return simfix::AcceptanceSite(seed); }

sim::Simulation SiteWithNlos(uint64_t seed, int anchors, double nlos,
                             const std::map<std::string, double>& per_device) {
  sim::SiteParams site;
  site.anchors = anchors;
  site.tags = 0;
  site.anchor_samples_min = 30;
  site.anchor_samples_max = 300;
  sim::RadioParams radio;
  radio.nlos_fraction = nlos;
  radio.device_nlos_fraction = per_device;
  return sim::SimulateSite(site, sim::FleetParams{}, radio, seed);
}

struct ZStats {
  double mean = 0, std = 0, max_abs = 0;
  int over3 = 0, n = 0;
};

ZStats Z(const CalibrationResult& r, const sim::Truth& truth) {
  ZStats s;
  std::vector<double> z;
  for (const DeviceDelay& d : r.devices) {
    z.push_back((d.delay_ticks - truth.Find(d.id)->delay_ticks) / d.stderr_ticks);
  }
  for (double v : z) s.mean += v / static_cast<double>(z.size());
  for (double v : z) {
    s.std += (v - s.mean) * (v - s.mean) / static_cast<double>(z.size() - 1);
    s.max_abs = std::max(s.max_abs, std::abs(v));
    s.over3 += std::abs(v) > 3;
  }
  s.std = std::sqrt(s.std);
  s.n = static_cast<int>(z.size());
  return s;
}

int Main(int argc, char** argv) {
  int seeds = 5;
  for (int k = 1; k + 1 < argc; k += 2) {
    if (std::string(argv[k]) == "--seeds") {
      seeds = std::atoi(argv[k + 1]);
    } else {
      std::fprintf(stderr, "unknown flag %s\n", argv[k]);
      return 2;
    }
  }
  std::printf("== 7. paper (PSO) vs the exact minimiser of (11); delay RMS in ticks ==\n");
  PaperVsExact("jig: 10 devices at 1 m, 5% NLOS, 600 samples/pair", seeds, Jig10, "jig:1");
  PaperVsExact("site: 20 anchors, 10% NLOS, 30-300 samples/pair", seeds, Site, "surveyed");

  std::printf("\n== 8. one heavily NLOS device: 10 anchors, A3 50%% NLOS, others 2%% ==\n");
  std::printf("%-5s %8s %12s %10s %10s %12s %10s %10s\n", "seed", "best rms", "best A3 err",
              "A3 stderr", "max|z|", "paper A3 err", "A3 stderr", "max|z|");
  for (int seed = 1; seed <= seeds; ++seed) {
    const sim::Simulation sim = SiteWithNlos(seed, 10, 0.02, {{"A3", 0.5}});
    const CalibrationDataset data = simfix::FeedDataset(
        sim, *Reference::Parse("surveyed", simfix::SurveyedPositions(sim.truth)));
    std::printf("%-5d", seed);
    for (Method m : {Method::kBest, Method::kPaper}) {
      const CalibrationResult r = Run(data, m);
      for (const DeviceDelay& d : r.devices) {
        if (d.id != "A3") continue;
        if (m == Method::kBest) std::printf(" %8.3f", simfix::DelayRmsTicks(r, sim.truth));
        std::printf(" %12.3f %10.3f", d.delay_ticks - sim.truth.Find(d.id)->delay_ticks,
                    d.stderr_ticks);
      }
      std::printf(" %10.2f", Z(r, sim.truth).max_abs);
    }
    std::printf("\n");
  }

  std::printf("\n== 9. z = (estimate - truth) / stderr, site 20 anchors, 30-300 samples/pair ==\n");
  std::printf("%-6s %-6s %-40s %8s %8s %8s %8s\n", "NLOS", "method", "std of z per seed", "pooled",
              "mean z", "rms z", "|z|>3");
  for (double nlos : {0.0, 0.05, 0.1, 0.2}) {
    for (Method m : {Method::kBest, Method::kPaper}) {
      std::string per_seed;
      double sum2 = 0, sum_z = 0, sum_z2 = 0;
      int n = 0, over3 = 0, count = 0;
      for (int seed = 1; seed <= seeds; ++seed) {
        const sim::Simulation sim = SiteWithNlos(seed, 20, nlos, {});
        const CalibrationDataset data = simfix::FeedDataset(
            sim, *Reference::Parse("surveyed", simfix::SurveyedPositions(sim.truth)));
        const ZStats z = Z(Run(data, m), sim.truth);
        sum_z += z.mean * z.n;
        sum_z2 += z.std * z.std * (z.n - 1) + z.mean * z.mean * z.n;
        count += z.n;
        char buf[16];
        std::snprintf(buf, sizeof buf, "%.2f ", z.std);
        per_seed += buf;
        sum2 += z.std * z.std * (z.n - 1);
        n += z.n - 1;
        over3 += z.over3;
      }
      std::printf("%-6.2f %-6s %-40s %8.2f %8.2f %8.2f %4d/%d\n", nlos, MethodName(m).c_str(),
                  per_seed.c_str(), std::sqrt(sum2 / n), sum_z / count, std::sqrt(sum_z2 / count),
                  over3, count);
    }
  }
  return 0;
}

}  // namespace
}  // namespace uwb::calibration

int main(int argc, char** argv) { return uwb::calibration::Main(argc, argv); }
