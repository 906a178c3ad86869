// Tag position history: appended by live positioning, read as a tag's track in a time range or
// as the latest fix per tag for dashboards. Appends are group-committed by the writer thread
// together with ingest; reads use pooled reader connections. Thread-safe.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace uwb::storage {

namespace internal {
struct StoreContext;
}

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

class PositionStore {
 public:
  explicit PositionStore(internal::StoreContext* context) : context_(context) {}

  // Appends in one transaction; returns after the commit. INVALID_ARGUMENT (nothing stored) for
  // an empty tag or non-finite coordinates.
  absl::Status Append(const std::vector<PositionFix>& fixes);

  // Fixes of `tag` with from_ns <= time_ns < to_ns in time order, at most `limit` (<= 0: all).
  absl::StatusOr<std::vector<PositionFix>> Track(
      const std::string& tag, int64_t from_ns = std::numeric_limits<int64_t>::min(),
      int64_t to_ns = std::numeric_limits<int64_t>::max(), int64_t limit = 0);
  // NOT_FOUND when the tag has no fix.
  absl::StatusOr<PositionFix> Latest(const std::string& tag);
  // The newest fix of every tag, by tag id.
  absl::StatusOr<std::vector<PositionFix>> LatestAll();

 private:
  internal::StoreContext* context_;
};

}  // namespace uwb::storage
