// A tracking run on the simulator, as tracking_eval prints it and the tracking tests check it:
// three tags walking random waypoints at one speed on a 2D site (6 anchors, 20 x 15 m) or a 3D
// one (8 anchors), a fraction of tag exchanges NLOS; the RMSE of the raw checked fixes (the
// published good ones) and of the filtered positions (every epoch after the track started),
// against the simulator's truth at each epoch's time, and the CPU time of one filter update.
#pragma once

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

inline constexpr double kTrackingRangeSigmaM = 0.023;  // RX stamp noise 8 ticks through ADS-TWR

struct TrackingErrors {
  double sum2 = 0;
  int n = 0;
  void Add(double e) { sum2 += e * e, ++n; }
  double Rmse() const { return n ? std::sqrt(sum2 / n) : NAN; }
};

struct TrackingRun {
  // raw: the good checked fixes; filtered: every epoch after the track started (also those
  // whose fix was not good, which raw leaves out); filtered_at_good: the epochs raw counts, so
  // the two compare like for like.
  TrackingErrors raw, filtered, filtered_at_good;
  int gated = 0, refused = 0, restarts = 0;
  double update_ns = 0;
  int updates = 0;
};

inline TrackingRun RunTracking(bool three_d, double speed, double nlos, double seconds,
                               uint64_t seed, const TrackingOptions& tracking) {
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
  check.range_sigma_m = kTrackingRangeSigmaM;
  std::map<std::string, TrackingFilter> filters;
  TrackingRun out;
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
        filter.Update(mean_ns, ranges, mode, fix.ok() ? &*fix : nullptr);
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
        if (fix.ok() && !good) {
          for (const std::string& why : fix->reasons) std::printf("      %s\n", why.c_str());
        }
      }
      out.filtered.Add(error(tracked->position_m));
      if (good) out.filtered_at_good.Add(error(tracked->position_m));
      out.gated += static_cast<int>(tracked->gated_anchors.size());
      out.refused += tracked->refused ? 1 : 0;
      out.restarts += tracked->restarted ? 1 : 0;
    }
  });
  return out;
}

}  // namespace uwb::positioning
