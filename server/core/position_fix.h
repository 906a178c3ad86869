// A tag's position fix as live positioning solves it, with its quality and, with the tracking
// filter on, the filtered track at the same epoch. Persisted by storage/positions.h, shown by
// the API through server/wire. Plain values; thread-compatible.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace uwb {

// The tracking filter's estimate at a fix's epoch (uwb-server --tracking-filter), beside the raw
// fix: filtered position, velocity and 1-sigma uncertainty.
struct TrackedPosition {
  // Updated: the epoch's ranges corrected the track; restarted: the track (re)started from this
  // fix; predicted: the epoch's ranges were refused (too fast, or most failed their gate), so
  // this is the prediction alone.
  enum class State { kUpdated, kRestarted, kPredicted };
  double x_m = 0, y_m = 0, z_m = 0;
  double vx_mps = 0, vy_mps = 0, vz_mps = 0;
  double horizontal_sigma_m = 0, vertical_sigma_m = 0;
  int32_t ranges_used = 0;
  std::vector<std::string> gated_anchors;  // ranges the innovation gate refused
  State state = State::kUpdated;
  friend bool operator==(const TrackedPosition&, const TrackedPosition&) = default;
};

struct PositionFix {
  std::string tag;
  int64_t time_ns = 0;  // Unix ns of the ranging it was solved from
  double x_m = 0, y_m = 0, z_m = 0;
  int32_t anchors_used = 0;
  double residual_rms_m = 0;              // NaN when unknown
  double dop = 0;                         // geometric dilution of precision; NaN when unknown
  std::optional<int64_t> calibration_id;  // job whose delays were applied, if any
  // What the fix's checks said: "good", "suspect", "outside_site"; "" unknown (stored before
  // schema 5). Anchors dropped from the fix as inconsistent (NLOS), and why / why not good.
  std::string quality;
  std::vector<std::string> excluded_anchors;
  std::string quality_reasons;    // "; "-separated
  double horizontal_sigma_m = 0;  // 1 sigma from the covariance; NaN when unknown
  double vertical_sigma_m = 0;
  std::optional<TrackedPosition> tracked;  // with the tracking filter on, once its track started
  friend bool operator==(const PositionFix&, const PositionFix&) = default;
};

}  // namespace uwb
