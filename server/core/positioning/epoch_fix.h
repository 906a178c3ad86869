// One closed ranging epoch of a tag solved into the fix the API shows (PositionFix): the ranges
// of anchors the fleet knows, the solve mode for the site and the tag's height, the checks
// (residuals, NLOS exclusion, site box), an uncalibrated tag's common range offset, and, with a
// track, the tracking filter's estimate at the same epoch. The live tracker (server/live) feeds
// it; this is the pure part. Not thread-safe per TagTrack (one tag, one owner).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "server/core/position_fix.h"
#include "server/core/positioning/checked_fix.h"
#include "server/core/positioning/tag_track.h"

namespace uwb::positioning {

// What a fix needs to know about the fleet; the tracker re-reads it from the store.
struct FleetGeometry {
  std::map<std::string, Eigen::Vector3d> anchors;        // surveyed anchors
  std::map<std::string, double> calibrated_delay_ticks;  // active calibration, then registry
  std::optional<int64_t> calibration_id;                 // the active calibration's job
  Site site;                                             // the anchors' box and height span
  std::map<std::string, TagHeight> tag_heights;          // per tag, from registry metadata

  // A device's total delay, and whether it is known (calibrated or programmed) or the default.
  std::pair<double, bool> Delay(const std::string& id) const;
};

struct EpochFixOptions {
  CheckOptions check;
  TagHeight default_height;  // the site's, unless the tag has its own
  double range_sigma_m = 0.023;
};

struct EpochFix {
  std::optional<PositionFix> fix;  // none: too few known anchors or a degenerate layout
  bool flagged = false;            // quality not good (published and stored all the same)
  int64_t anchors_excluded = 0;
};

// `ranges_m`: anchor id and range, metres, in arrival order; anchors the fleet does not know
// (deleted since) are left out. `track` null: no tracking filter.
EpochFix SolveEpoch(const std::string& tag, int64_t time_ns,
                    const std::vector<std::pair<std::string, double>>& ranges_m,
                    const FleetGeometry& fleet, const EpochFixOptions& options, TagTrack* track);

}  // namespace uwb::positioning
