// Tracking filter accuracy on the project's simulator (issue 10 #5): tags walking at 0.5, 1, 2
// and 5 m/s on a 2D site (6 anchors, 20 x 15 m) and a 3D one (8 anchors), line of sight and
// with 10 % of tag exchanges NLOS; per speed and seed the RMSE of the raw checked fixes (the
// published good ones) and of the filtered positions (every epoch after the track started),
// against the simulator's truth at each epoch's time, and the CPU time of one filter update. The
// filter adds no waiting: its position for an epoch is ready when the epoch's raw fix is.
// Usage: tracking_eval [--seeds N] [--seconds S] [--accel SIGMA_MPS2] [--gate SIGMAS]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "client/sim/scenario.h"
#include "server/core/positioning/checked_fix.h"
#include "server/core/positioning/tracking_filter.h"
#include "tests/positioning/sim_epochs.h"

namespace uwb::positioning {
namespace {

constexpr double kRangeSigmaM = 0.023;  // RX stamp noise 8 ticks through ADS-TWR

struct Errors {
  double sum2 = 0;
  int n = 0;
  void Add(double e) { sum2 += e * e, ++n; }
  double Rmse() const { return n ? std::sqrt(sum2 / n) : NAN; }
};

struct Result {
  Errors raw, filtered;
  int gated = 0, refused = 0, restarts = 0;
  double update_ns = 0;
  int updates = 0;
};

Result Run(bool three_d, double speed, double nlos, double seconds, uint64_t seed,
           const TrackingOptions& tracking) {
  sim::SiteParams site;
  site.anchors = three_d ? 8 : 6;
  site.three_d = three_d;
  site.anchor_samples_min = site.anchor_samples_max = 0;
  site.tag_speed_mps = speed;
  site.duration_s = seconds;
  site.tags = 3;
  sim::RadioParams radio;
  radio.tag_nlos_fraction = nlos;
  const sim::Simulation sim = sim::SimulateSite(site, {}, radio, seed);
  const sim::Truth& truth = sim.truth;
  std::vector<Eigen::Vector3d> anchors;
  for (const sim::TruthDevice& d : truth.devices) {
    if (d.position_m) anchors.push_back(*d.position_m);
  }
  const Site layout = MakeSite(anchors);
  CheckOptions check;
  check.range_sigma_m = kRangeSigmaM;
  std::map<std::string, TrackingFilter> filters;
  Result out;
  ForEachEpoch(sim, [&](const std::string& tag, const std::vector<AnchorRange>& ranges,
                        int64_t mean_ns) {
    const Eigen::Vector3d at = *truth.PositionAt(tag, mean_ns);
    const FixOptions mode = ModeFor(layout, TagHeight{}, check);
    absl::StatusOr<CheckedFix> fix = SolveCheckedFix(ranges, layout, mode, check);
    const bool good = fix.ok() && fix->quality == FixQuality::kGood;
    auto error = [&](const Eigen::Vector3d& p) {
      const Eigen::Vector3d d = p - at;
      return three_d ? d.norm() : d.head(2).norm();
    };
    if (good) out.raw.Add(error(fix->fix.position_m));
    TrackingFilter& filter = filters.try_emplace(tag, tracking).first->second;
    const auto begin = std::chrono::steady_clock::now();
    std::optional<TrackedFix> tracked =
        filter.Update(mean_ns, ranges, mode, good ? &*fix : nullptr);
    out.update_ns +=
        std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - begin).count();
    ++out.updates;
    if (tracked) {
      if (std::getenv("EVAL_DEBUG") &&
          error(tracked->position_m) > std::atof(std::getenv("EVAL_DEBUG"))) {
        std::printf(
            "  %s t %.1f filt %.3f raw %s %.3f gated %zu manoeuvre %d refused %d restart %d\n",
            tag.c_str(), (mean_ns % 100'000'000'000) * 1e-9, error(tracked->position_m),
            good ? "good" : "none", fix.ok() ? error(fix->fix.position_m) : -1.0,
            tracked->gated_anchors.size(), tracked->manoeuvre, tracked->refused,
            tracked->restarted);
      }
      out.filtered.Add(error(tracked->position_m));
      out.gated += static_cast<int>(tracked->gated_anchors.size());
      out.refused += tracked->refused ? 1 : 0;
      out.restarts += tracked->restarted ? 1 : 0;
    }
  });
  return out;
}

int Main(int argc, char** argv) {
  int seeds = 3;
  double seconds = 30;
  TrackingOptions tracking;
  tracking.range_sigma_m = kRangeSigmaM;
  for (int k = 1; k + 1 < argc; k += 2) {
    const std::string flag = argv[k];
    if (flag == "--seeds") seeds = std::atoi(argv[k + 1]);
    if (flag == "--seconds") seconds = std::atof(argv[k + 1]);
    if (flag == "--accel") tracking.accel_sigma_mps2 = std::atof(argv[k + 1]);
    if (flag == "--gate") tracking.gate_sigma = std::atof(argv[k + 1]);
  }
  std::printf(
      "range sigma %.3f m; 3 tags x %.0f s at 10 Hz per run; RMSE of raw good fixes and of the "
      "filtered position (horizontal in 2d, 3D in 3d), m\n",
      kRangeSigmaM, seconds);
  std::printf("%-4s %5s %5s %4s | %9s %9s %6s | %6s %6s %6s | %8s\n", "site", "speed", "nlos",
              "seed", "raw RMSE", "filt RMSE", "ratio", "gated", "refus", "restrt", "upd us");
  for (bool three_d : {false, true}) {
    for (double speed : {0.5, 1.0, 2.0, 5.0}) {
      for (double nlos : {0.0, 0.1}) {
        for (int seed = 1; seed <= seeds; ++seed) {
          const Result r = Run(three_d, speed, nlos, seconds, seed, tracking);
          std::printf("%-4s %5.1f %5.2f %4d | %9.4f %9.4f %6.2f | %6d %6d %6d | %8.2f\n",
                      three_d ? "3d" : "2d", speed, nlos, seed, r.raw.Rmse(), r.filtered.Rmse(),
                      r.filtered.Rmse() / r.raw.Rmse(), r.gated, r.refused, r.restarts,
                      r.update_ns / std::max(1, r.updates) * 1e-3);
        }
      }
    }
  }
  return 0;
}

}  // namespace
}  // namespace uwb::positioning

int main(int argc, char** argv) { return uwb::positioning::Main(argc, argv); }
