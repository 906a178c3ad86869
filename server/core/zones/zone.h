// Zones for geofencing: a named simple polygon in the site's horizontal plane, optionally limited
// to a height band. Validation (what an operator may define) and the geometry the occupancy
// state machine needs: containment and the signed distance to the zone's boundary. Pure
// functions; thread-safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace uwb::zones {

inline constexpr size_t kMaxVertices = 1000;  // the self-intersection check is O(n^2)
inline constexpr size_t kMaxZones = 1000;     // every fix is tested against every zone
inline constexpr double kMaxCoordinateM = 1e6;

struct Vertex {
  double x_m = 0, y_m = 0;  // site frame, metres
  friend bool operator==(const Vertex&, const Vertex&) = default;
};

struct Zone {
  std::string id;  // user-given name, validated like a device id
  // The boundary, in order (either orientation), closed implicitly: the first vertex is not
  // repeated at the end.
  std::vector<Vertex> polygon;
  // The height band, metres, both or neither: a tag counts only with z_min_m <= z <= z_max_m.
  std::optional<double> z_min_m, z_max_m;
  friend bool operator==(const Zone&, const Zone&) = default;
};

// A zone as registered: the operator's polygon, when it was made, and who is inside now.
struct ZoneRecord {
  Zone zone;
  int64_t created_ns = 0;              // store clock
  std::vector<std::string> occupants;  // tags inside now, by id
  friend bool operator==(const ZoneRecord&, const ZoneRecord&) = default;
};

// INVALID_ARGUMENT naming the field, the value and what is accepted: a bad id; fewer than 3 or
// more than kMaxVertices vertices; a coordinate that is not finite or beyond kMaxCoordinateM;
// a repeated vertex; an edge crossing or touching another (the polygon must be simple); zero
// area; only one of the z bounds, or z_min_m >= z_max_m.
absl::Status ValidateZone(const Zone& zone);

// Signed distance of a point to the zone's boundary, metres: > 0 inside, < 0 outside. It is the
// smallest of the horizontal signed distance to the polygon and the distances to the two height
// bounds (when set), so `d >= m` means "inside the zone shrunk by m in every direction" and
// `d < -m` "outside the zone grown by m (horizontally by a disc, vertically by m)". Expects a
// valid zone.
double SignedDistanceM(const Zone& zone, double x_m, double y_m, double z_m);

// The point is inside or on the boundary (SignedDistanceM >= 0). Expects a valid zone.
bool Contains(const Zone& zone, double x_m, double y_m, double z_m);

}  // namespace uwb::zones
