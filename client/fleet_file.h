// The fleet list as a CSV file: one device per line, header `id,role,x_m,y_m,z_m,delay_ticks`
// (columns in any order; the position and delay columns are optional and may be empty: an
// empty or missing field means "not stated", never "clear it"). Written by uwb-sim (`--fleet`)
// and by site surveys, read by `uwbctl devices import`. Bad lines are reported by number.
// Pure functions; thread-safe.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace uwb {

struct FleetEntry {
  std::string id;
  std::string role;                                 // "anchor" or "tag"
  std::optional<std::array<double, 3>> position_m;  // site frame, metres
  std::optional<double> delay_ticks;                // total antenna delay programmed, ticks
  friend bool operator==(const FleetEntry&, const FleetEntry&) = default;
};

// INVALID_ARGUMENT naming the line for the first bad line (nothing is half-imported).
absl::StatusOr<std::vector<FleetEntry>> ReadFleetFile(const std::string& path);
absl::Status WriteFleetFile(const std::string& path, const std::vector<FleetEntry>& entries);

}  // namespace uwb
