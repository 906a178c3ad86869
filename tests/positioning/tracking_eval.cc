// Tracking filter accuracy on the project's simulator (issue 10 #5): tags walking at 0.5, 1, 2
// and 5 m/s on a 2D site (6 anchors, 20 x 15 m) and a 3D one (8 anchors), line of sight and
// with 10 % of tag exchanges NLOS; per speed and seed the RMSE of the raw checked fixes (the
// published good ones) and of the filtered positions (every epoch after the track started),
// against the simulator's truth at each epoch's time, and the CPU time of one filter update. The
// filter adds no waiting: its position for an epoch is ready when the epoch's raw fix is.
// Usage: tracking_eval [--seeds N] [--seconds S] [--accel SIGMA_MPS2] [--gate SIGMAS]
//   [--nlos FRACTION] [--manoeuvre-accel SIGMA_MPS2] [--steady-sojourn S] [--manoeuvre-sojourn S]
//   [--site 2d|3d] [--speed MPS]   (one site or one speed only; EVAL_DEBUG=METRES prints the
//   epochs whose filtered error exceeds it)
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "tests/positioning/tracking_run.h"

namespace uwb::positioning {
namespace {

int Main(int argc, char** argv) {
  int seeds = 3;
  double seconds = 30;
  double nlos_fraction = 0.1;
  std::string only_site;
  double only_speed = 0;
  TrackingOptions tracking;
  tracking.range_sigma_m = kTrackingRangeSigmaM;
  for (int k = 1; k + 1 < argc; k += 2) {
    const std::string flag = argv[k];
    if (flag == "--seeds") seeds = std::atoi(argv[k + 1]);
    if (flag == "--seconds") seconds = std::atof(argv[k + 1]);
    if (flag == "--accel") tracking.accel_sigma_mps2 = std::atof(argv[k + 1]);
    if (flag == "--gate") tracking.gate_sigma = std::atof(argv[k + 1]);
    if (flag == "--nlos") nlos_fraction = std::atof(argv[k + 1]);
    if (flag == "--manoeuvre-accel") tracking.manoeuvre_accel_sigma_mps2 = std::atof(argv[k + 1]);
    if (flag == "--steady-sojourn") tracking.steady_sojourn_s = std::atof(argv[k + 1]);
    if (flag == "--manoeuvre-sojourn") tracking.manoeuvre_sojourn_s = std::atof(argv[k + 1]);
    if (flag == "--site") only_site = argv[k + 1];
    if (flag == "--speed") only_speed = std::atof(argv[k + 1]);
  }
  std::printf(
      "range sigma %.3f m; 3 tags x %.0f s at 10 Hz per run; RMSE of raw good fixes and of the "
      "filtered position (horizontal in 2d, 3D in 3d), m; @good: the filtered RMSE at the "
      "epochs whose raw fix is good (raw leaves the others out)\n",
      kTrackingRangeSigmaM, seconds);
  std::printf("%-4s %5s %5s %4s | %9s %9s %6s %9s | %6s %6s %6s | %8s\n", "site", "speed", "nlos",
              "seed", "raw RMSE", "filt RMSE", "ratio", "filt@good", "gated", "refus", "restrt",
              "upd us");
  for (bool three_d : {false, true}) {
    if (!only_site.empty() && only_site != (three_d ? "3d" : "2d")) continue;
    for (double speed : {0.5, 1.0, 2.0, 5.0}) {
      if (only_speed > 0 && speed != only_speed) continue;
      for (double nlos : {0.0, nlos_fraction}) {
        for (int seed = 1; seed <= seeds; ++seed) {
          const TrackingRun r = RunTracking(three_d, speed, nlos, seconds, seed, tracking);
          std::printf("%-4s %5.1f %5.2f %4d | %9.4f %9.4f %6.2f %9.4f | %6d %6d %6d | %8.2f\n",
                      three_d ? "3d" : "2d", speed, nlos, seed, r.raw.Rmse(), r.filtered.Rmse(),
                      r.filtered.Rmse() / r.raw.Rmse(), r.filtered_at_good.Rmse(), r.gated,
                      r.refused, r.restarts, r.update_ns / std::max(1, r.updates) * 1e-3);
        }
      }
    }
  }
  return 0;
}

}  // namespace
}  // namespace uwb::positioning

int main(int argc, char** argv) { return uwb::positioning::Main(argc, argv); }
