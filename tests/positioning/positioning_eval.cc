// Live-positioning accuracy on the project's simulator against its truth and the Cramer-Rao
// bound, before (the plain LM fix, tag at z = 0) and after (residual checks with anchor
// exclusion, site box, tag height): per case and seed, RMSE / p95 / max of the published (good)
// fixes, how many were flagged, the worst error of any fix, and the CRLB. Ranges use the true
// delays (a perfect calibration), so what remains is noise, NLOS and the solver. Then the
// paper's Table 2 analogue: position error per test point for the rough / official / paper /
// best calibrations of the paper's jig.
// Usage: positioning_eval [--seeds N] [--case NAME]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "Eigen/Dense"
#include "absl/strings/str_format.h"
#include "client/sim/radio.h"
#include "client/sim/scenario.h"
#include "server/core/calibration/calibration.h"
#include "server/core/positioning/checked_fix.h"
#include "tests/calibration/sim_fixture.h"
#include "tests/positioning/sim_epochs.h"

namespace uwb::positioning {
namespace {

constexpr double kRangeSigmaM = 0.023;  // RX stamp noise 8 ticks through ADS-TWR

struct Case {
  std::string name;
  sim::SiteParams site;
  double tag_nlos = 0;
  TagHeight after_height;      // what the site / registry knows
  bool per_tag_truth = false;  // registry holds each tag's true height (sigma from after_height)
};

std::vector<Case> Cases() {
  std::vector<Case> out;
  auto two_d = [](const std::string& name, double nlos) {
    Case c;
    c.name = name;
    c.site.anchors = 6;
    c.site.anchor_samples_min = c.site.anchor_samples_max = 0;
    c.tag_nlos = nlos;
    return c;
  };
  out.push_back(two_d("2d-los", 0));
  out.push_back(two_d("2d-nlos10", 0.1));
  out.push_back(two_d("2d-nlos20", 0.2));
  for (double nlos : {0.0, 0.1}) {
    Case c;
    c.name = nlos > 0 ? "3d-nlos10" : "3d-los";
    c.site.anchors = 8;
    c.site.three_d = true;
    c.site.anchor_samples_min = c.site.anchor_samples_max = 0;
    c.tag_nlos = nlos;
    out.push_back(c);
  }
  Case h = two_d("2d-a2.5-t1", 0);
  h.site.anchor_height_m = 2.5;
  h.site.tag_height_m = 1.0;
  h.after_height = {1.0, 0.05, false};
  out.push_back(h);
  Case h10 = h;
  h10.name = "2d-a2.5-t1-nlos10";
  h10.tag_nlos = 0.1;
  out.push_back(h10);
  Case t = out[3];
  t.name = "3d-los-tagheight";
  t.after_height = {0, 0.05, true};
  t.per_tag_truth = true;
  out.push_back(t);
  return out;
}

struct Stats {
  int fixes = 0, flagged = 0, excluded = 0;
  std::vector<double> errors;  // published (good) fixes; horizontal in 2D, 3D in 3D
  std::vector<double> vertical;
  double worst_any = 0;  // of every fix, flagged or not
  double Rmse() const {
    double s = 0;
    for (double e : errors) s += e * e;
    return errors.empty() ? NAN : std::sqrt(s / errors.size());
  }
  double Quantile(double q) const {
    std::vector<double> e = errors;
    std::sort(e.begin(), e.end());
    return e.empty() ? NAN : e[std::min(e.size() - 1, static_cast<size_t>(q * e.size()))];
  }
  double Median(std::vector<double> v) const {
    std::sort(v.begin(), v.end());
    return v.empty() ? NAN : v[v.size() / 2];
  }
};

// The bound for the coordinates the fix solves, with the prior's information when one is used.
double CrlbTrace(const std::vector<AnchorRange>& ranges, const Eigen::Vector3d& truth,
                 const FixOptions& o, double sigma, bool three_d_error) {
  const int k = o.dimensions == Dimensions::k2D ? 2 : 3;
  Eigen::MatrixXd f = Eigen::MatrixXd::Zero(k, k);
  for (const AnchorRange& r : ranges) {
    const Eigen::Vector3d u = (truth - r.anchor_m).normalized();
    f += u.head(k) * u.head(k).transpose() / (sigma * sigma);
  }
  if (k == 3 && o.height_prior) f(2, 2) += 1 / std::pow(o.height_prior->sigma_m, 2);
  const Eigen::MatrixXd c = f.inverse();
  return three_d_error ? c.trace() : c(0, 0) + c(1, 1);
}

void RunCase(const Case& c, uint64_t seed, bool after, Stats& st) {
  sim::RadioParams radio;
  radio.tag_nlos_fraction = c.tag_nlos;
  const sim::Simulation sim = sim::SimulateSite(c.site, {}, radio, seed);
  const sim::Truth& truth = sim.truth;
  std::vector<Eigen::Vector3d> anchors;
  for (const sim::TruthDevice& d : truth.devices) {
    if (d.position_m) anchors.push_back(*d.position_m);
  }
  const Site site = MakeSite(anchors);
  CheckOptions check;
  check.enabled = after;
  check.range_sigma_m = kRangeSigmaM;
  const bool three_d = c.site.three_d;
  ForEachEpoch(
      sim, [&](const std::string& tag, const std::vector<AnchorRange>& ranges, int64_t mean_ns) {
        const Eigen::Vector3d at = *truth.PositionAt(tag, mean_ns);
        TagHeight height = after ? c.after_height : TagHeight{};
        if (after && c.per_tag_truth) height.height_m = at.z();
        const FixOptions o = ModeFor(site, height, check);
        absl::StatusOr<CheckedFix> fix = SolveCheckedFix(ranges, site, o, check);
        if (!fix.ok()) return;
        ++st.fixes;
        const Eigen::Vector3d d = fix->fix.position_m - at;
        const double err = three_d ? d.norm() : d.head(2).norm();
        st.worst_any = std::max(st.worst_any, err);
        if (fix->quality != FixQuality::kGood) {
          ++st.flagged;
          return;
        }
        if (!fix->excluded_anchors.empty()) ++st.excluded;
        if (after && std::getenv("EVAL_DEBUG") && err > 0.2) {
          std::printf("  bad fix err %.3f chi2 %.2f dof %d excl", err, fix->fix.chi2, fix->fix.dof);
          for (const std::string& a : fix->excluded_anchors) std::printf(" %s", a.c_str());
          std::printf(" | range errors:");
          for (const AnchorRange& r : ranges) {
            std::printf(" %s %+.3f", r.anchor_id.c_str(), r.range_m - (at - r.anchor_m).norm());
          }
          std::printf("\n");
        }
        st.errors.push_back(err);
        st.vertical.push_back(std::abs(d.z()));
      });
}

// The CRLB of a case: the LOS bound at the true positions with every anchor (the same paths).
double CaseCrlb(const Case& c, uint64_t seed) {
  const sim::Simulation sim = sim::SimulateSite(c.site, {}, {}, seed);
  std::vector<AnchorRange> anchors;
  std::vector<Eigen::Vector3d> points;
  for (const sim::TruthDevice& d : sim.truth.devices) {
    if (d.position_m) {
      anchors.push_back({d.id, *d.position_m, 0});
      points.push_back(*d.position_m);
    }
  }
  const Site site = MakeSite(points);
  double sum = 0;
  int n = 0;
  for (const auto& [tag, path] : sim.truth.trajectories) {
    for (const sim::TrajectoryPoint& p : path) {
      TagHeight height = c.after_height;
      if (c.per_tag_truth) height.height_m = p.position_m.z();
      CheckOptions check;
      FixOptions o = ModeFor(site, height, check);
      sum += CrlbTrace(anchors, p.position_m, o, kRangeSigmaM, c.site.three_d);
      ++n;
    }
  }
  return std::sqrt(sum / n);
}

void PrintCases(int seeds, const std::string& only) {
  std::printf(
      "range sigma %.3f m; errors horizontal for 2d cases, 3D for 3d cases; "
      "'after' counts only published (good) fixes\n",
      kRangeSigmaM);
  std::printf("%-20s %4s | %8s %8s %8s | %8s %8s %8s %6s %6s %6s %8s %8s | %8s %6s\n", "case",
              "seed", "bef RMSE", "bef p95", "bef max", "aft RMSE", "aft p95", "aft max", "fixes",
              "flag", "excl", "any max", "med |dz|", "CRLB", "ratio");
  for (const Case& c : Cases()) {
    if (!only.empty() && c.name != only) continue;
    for (int seed = 1; seed <= seeds; ++seed) {
      Stats before, after;
      RunCase(c, seed, false, before);
      RunCase(c, seed, true, after);
      const double crlb = CaseCrlb(c, seed);
      std::printf(
          "%-20s %4d | %8.4f %8.4f %8.4f | %8.4f %8.4f %8.4f %6d %6d %6d %8.4f %8.4f | %8.4f "
          "%6.2f\n",
          c.name.c_str(), seed, before.Rmse(), before.Quantile(0.95), before.Quantile(1.0),
          after.Rmse(), after.Quantile(0.95), after.Quantile(1.0), after.fixes, after.flagged,
          after.excluded, after.worst_any, after.Median(after.vertical), crlb, after.Rmse() / crlb);
    }
  }
}

// --- Table 2: the paper's positioning test on the simulator --------------------------------

void PrintTable2(int seeds) {
  using calibration::Method;
  const std::vector<Method> methods = {Method::kRough, Method::kOfficial, Method::kPaper,
                                       Method::kBest};
  const Eigen::Vector3d anchor_m[3] = {{0, 0, 0}, {4, 0, 0}, {2, 3.46, 0}};
  const Eigen::Vector3d points[4] = {{1.0, 1.0, 0}, {3.0, 1.0, 0}, {2.0, 2.5, 0}, {2.0, 1.5, 0}};
  std::printf(
      "\n== Table 2 analogue: the paper's jig (A0, A1, A2, T0; 2 m; 900/pair) calibrated "
      "by each method; T0 at P1-P4 among A0 (0,0), A1 (4,0), A2 (2,3.46), 500 exchanges "
      "per anchor, mean range, 2D fix; error m ==\n");
  std::printf("%4s %-4s %10s %10s %10s %10s\n", "seed", "pt", "rough", "official", "paper", "best");
  std::vector<std::vector<double>> mean(4, std::vector<double>(methods.size(), 0));
  const calibration::Reference jig = *calibration::Reference::Parse("jig:2");
  for (int seed = 1; seed <= seeds; ++seed) {
    const sim::Simulation cal = sim::SimulateJig({}, {}, {}, seed);
    const calibration::CalibrationDataset dataset = calibration::simfix::FeedDataset(cal, jig);
    std::vector<std::map<std::string, double>> delays;
    for (Method m : methods) {
      absl::StatusOr<calibration::CalibrationResult> r = calibration::Calibrate(dataset, m);
      if (!r.ok()) {
        std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
        std::exit(1);
      }
      delays.emplace_back();
      for (const calibration::DeviceDelay& d : r->devices) delays.back()[d.id] = d.delay_ticks;
    }
    // The same four units, now placed for the positioning test.
    std::vector<sim::SimDevice> dev;
    sim::Rng rng(1000 + seed);
    for (const sim::TruthDevice& t : cal.truth.devices) {
      sim::SimDevice d;
      d.id = t.id;
      d.tx_delay_ticks = d.rx_delay_ticks = t.physical_delay_ticks / 2;
      d.ppm = t.ppm;
      d.clock_origin_ticks = static_cast<long double>(rng.Bits() & kTimestampMask);
      dev.push_back(d);
    }
    for (int p = 0; p < 4; ++p) {
      std::vector<std::vector<double>> sum(methods.size(), std::vector<double>(3, 0));
      long double t = 0;
      for (int a = 0; a < 3; ++a) {
        const double dist = (points[p] - anchor_m[a]).norm();
        for (int k = 0; k < 500; ++k) {
          sim::ExchangeParams x;
          x.reply1_ticks = SecondsToTicks(1e-6 * rng.Uniform(280, 320));
          x.reply2_ticks = SecondsToTicks(1e-6 * rng.Uniform(480, 520));
          x.rx_noise_sigma_ticks = 8;
          const sim::ExchangeResult r = sim::SimulateExchange(
              dev[a], dev[3], t, [dist](long double) { return dist; }, x, rng);
          t = r.end_ticks + SecondsToTicks(0.01);
          const DsTwrIntervals iv = ComputeIntervals(r.timestamps);
          for (size_t m = 0; m < methods.size(); ++m) {
            const double pair = delays[m][dev[a].id] + delays[m][dev[3].id];
            sum[m][a] += TicksToMeters(DelayCorrectedAdsTofTicks(iv, pair));
          }
        }
      }
      std::printf("%4d P%-3d", seed, p + 1);
      for (size_t m = 0; m < methods.size(); ++m) {
        std::vector<AnchorRange> ranges;
        for (int a = 0; a < 3; ++a) {
          ranges.push_back({dev[a].id, anchor_m[a], sum[m][a] / 500});
        }
        FixOptions o;
        o.dimensions = Dimensions::k2D;
        absl::StatusOr<Fix> fix = SolveFix(ranges, o);
        const double err = fix.ok() ? (fix->position_m - points[p]).head(2).norm() : NAN;
        mean[p][m] += err / seeds;
        std::printf(" %10.4f", err);
      }
      std::printf("\n");
    }
  }
  for (int p = 0; p < 4; ++p) {
    std::printf("mean P%-3d", p + 1);
    for (double e : mean[p]) std::printf(" %10.4f", e);
    std::printf("\n");
  }
  std::printf("(paper, measured: rough 0.12-0.19, official 0.10-0.18, proposed 0.05-0.10 m)\n");
}

int Main(int argc, char** argv) {
  int seeds = 5;
  std::string only;
  bool table2 = true;
  for (int k = 1; k < argc; ++k) {
    const std::string flag = argv[k];
    if (flag == "--seeds" && k + 1 < argc) {
      seeds = std::atoi(argv[++k]);
    } else if (flag == "--case" && k + 1 < argc) {
      only = argv[++k];
      table2 = false;
    } else if (flag == "--no-table2") {
      table2 = false;
    } else {
      std::fprintf(stderr, "usage: positioning_eval [--seeds N] [--case NAME] [--no-table2]\n");
      return 2;
    }
  }
  PrintCases(seeds, only);
  if (table2) PrintTable2(seeds);
  return 0;
}

}  // namespace
}  // namespace uwb::positioning

int main(int argc, char** argv) { return uwb::positioning::Main(argc, argv); }
