#include "server/core/zones/zone.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "server/core/sample_validation.h"

namespace uwb::zones {
namespace {

// Twice the signed area of the triangle (a, b, c): > 0 counter-clockwise, 0 collinear. Exact
// zero tests are deliberate: coordinates are an operator's numbers, and a vertex exactly on
// another edge is the case to refuse.
double Cross(const Vertex& a, const Vertex& b, const Vertex& c) {
  return (b.x_m - a.x_m) * (c.y_m - a.y_m) - (b.y_m - a.y_m) * (c.x_m - a.x_m);
}

int Sign(double v) { return (v > 0) - (v < 0); }

// `p` lies on segment a-b, given that the three are collinear.
bool OnSegment(const Vertex& a, const Vertex& b, const Vertex& p) {
  return std::min(a.x_m, b.x_m) <= p.x_m && p.x_m <= std::max(a.x_m, b.x_m) &&
         std::min(a.y_m, b.y_m) <= p.y_m && p.y_m <= std::max(a.y_m, b.y_m);
}

// Segments p1-p2 and q1-q2 share at least one point (crossing or touching).
bool SegmentsMeet(const Vertex& p1, const Vertex& p2, const Vertex& q1, const Vertex& q2) {
  const int o1 = Sign(Cross(p1, p2, q1)), o2 = Sign(Cross(p1, p2, q2));
  const int o3 = Sign(Cross(q1, q2, p1)), o4 = Sign(Cross(q1, q2, p2));
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;
  return (o1 == 0 && OnSegment(p1, p2, q1)) || (o2 == 0 && OnSegment(p1, p2, q2)) ||
         (o3 == 0 && OnSegment(q1, q2, p1)) || (o4 == 0 && OnSegment(q1, q2, p2));
}

double SegmentDistance(const Vertex& a, const Vertex& b, double x, double y) {
  const double dx = b.x_m - a.x_m, dy = b.y_m - a.y_m;
  const double length2 = dx * dx + dy * dy;  // > 0: validation refuses repeated vertices
  const double t = std::clamp(((x - a.x_m) * dx + (y - a.y_m) * dy) / length2, 0.0, 1.0);
  return std::hypot(x - (a.x_m + t * dx), y - (a.y_m + t * dy));
}

// Even-odd ray crossing; for a simple polygon the same as the winding rule.
bool InsidePolygon(const std::vector<Vertex>& polygon, double x, double y) {
  bool inside = false;
  for (size_t i = 0, j = polygon.size() - 1; i < polygon.size(); j = i++) {
    const Vertex& a = polygon[i];
    const Vertex& b = polygon[j];
    if ((a.y_m > y) != (b.y_m > y) && x < (b.x_m - a.x_m) * (y - a.y_m) / (b.y_m - a.y_m) + a.x_m) {
      inside = !inside;
    }
  }
  return inside;
}

std::string Edge(size_t k, size_t n) {
  return absl::StrCat("edge ", k, " (vertex ", k, " -> ", (k + 1) % n, ")");
}

}  // namespace

absl::Status ValidateZone(const Zone& zone) {
  if (auto problem = DeviceIdProblem(zone.id)) {
    return absl::InvalidArgumentError(absl::StrCat("zone.id: ", *problem));
  }
  const std::vector<Vertex>& p = zone.polygon;
  const size_t n = p.size();
  if (n < 3 || n > kMaxVertices) {
    return absl::InvalidArgumentError(absl::StrCat("zone '", zone.id, "': polygon has ", n,
                                                   " vertices; 3 to ", kMaxVertices,
                                                   " are accepted"));
  }
  for (size_t k = 0; k < n; ++k) {
    for (const auto& [name, v] : {std::pair{"x_m", p[k].x_m}, std::pair{"y_m", p[k].y_m}}) {
      if (!std::isfinite(v) || std::abs(v) > kMaxCoordinateM) {
        return absl::InvalidArgumentError(
            absl::StrCat("zone '", zone.id, "': polygon[", k, "].", name, " = ", v,
                         " is not accepted; expected finite metres within +-", kMaxCoordinateM));
      }
    }
  }
  for (size_t k = 0; k < n; ++k) {
    if (p[k] == p[(k + 1) % n]) {
      return absl::InvalidArgumentError(
          k + 1 == n
              ? absl::StrCat("zone '", zone.id, "': the last vertex repeats the first (", p[k].x_m,
                             ",", p[k].y_m, "); the polygon is closed implicitly, leave it out")
              : absl::StrCat("zone '", zone.id, "': polygon[", k + 1, "] repeats polygon[", k,
                             "] (", p[k].x_m, ",", p[k].y_m,
                             "); consecutive vertices must differ"));
    }
  }
  // Simple polygon: adjacent edges meet only at their shared vertex (no fold back along one
  // line), other edges not at all. O(n^2) pairs, at most ~5e5 for kMaxVertices.
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = i + 1; j < n; ++j) {
      const Vertex &a = p[i], &b = p[(i + 1) % n], &c = p[j], &d = p[(j + 1) % n];
      bool bad;
      if (j == i + 1 || (i == 0 && j == n - 1)) {
        // Shared vertex s; the other two ends u (of edge i or j) and w.
        const Vertex& s = j == i + 1 ? b : a;
        const Vertex& u = j == i + 1 ? a : b;
        const Vertex& w = j == i + 1 ? d : c;
        bad = Cross(u, s, w) == 0 &&
              (u.x_m - s.x_m) * (w.x_m - s.x_m) + (u.y_m - s.y_m) * (w.y_m - s.y_m) > 0;
      } else {
        bad = SegmentsMeet(a, b, c, d);
      }
      if (bad) {
        return absl::InvalidArgumentError(absl::StrCat(
            "zone '", zone.id, "': polygon ", Edge(i, n), " and ", Edge(j, n),
            " cross or overlap; the polygon must be simple (edges meet only at their shared "
            "vertices), with the vertices in boundary order"));
      }
    }
  }
  double twice_area = 0;
  for (size_t k = 0; k < n; ++k) twice_area += Cross(Vertex{}, p[k], p[(k + 1) % n]);
  if (twice_area == 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "zone '", zone.id, "': polygon area = 0 m^2 is not accepted; expected a positive area"));
  }
  if (zone.z_min_m.has_value() != zone.z_max_m.has_value()) {
    return absl::InvalidArgumentError(
        absl::StrCat("zone '", zone.id, "': only ", zone.z_min_m ? "z_min_m" : "z_max_m",
                     " is set; give both z_min_m and z_max_m for a height band, or neither"));
  }
  if (zone.z_min_m) {
    const double lo = *zone.z_min_m, hi = *zone.z_max_m;
    for (const auto& [name, v] : {std::pair{"z_min_m", lo}, std::pair{"z_max_m", hi}}) {
      if (!std::isfinite(v) || std::abs(v) > kMaxCoordinateM) {
        return absl::InvalidArgumentError(
            absl::StrCat("zone '", zone.id, "': ", name, " = ", v,
                         " is not accepted; expected finite metres within +-", kMaxCoordinateM));
      }
    }
    if (!(lo < hi)) {
      return absl::InvalidArgumentError(
          absl::StrCat("zone '", zone.id, "': z_min_m = ", lo, ", z_max_m = ", hi,
                       " is not accepted; expected z_min_m < z_max_m"));
    }
  }
  return absl::OkStatus();
}

double SignedDistanceM(const Zone& zone, double x_m, double y_m, double z_m) {
  double edge = std::numeric_limits<double>::infinity();
  const size_t n = zone.polygon.size();
  for (size_t k = 0; k < n; ++k) {
    edge = std::min(edge, SegmentDistance(zone.polygon[k], zone.polygon[(k + 1) % n], x_m, y_m));
  }
  double d = InsidePolygon(zone.polygon, x_m, y_m) ? edge : -edge;
  if (zone.z_min_m) d = std::min({d, z_m - *zone.z_min_m, *zone.z_max_m - z_m});
  return d;
}

bool Contains(const Zone& zone, double x_m, double y_m, double z_m) {
  return SignedDistanceM(zone, x_m, y_m, z_m) >= 0;
}

}  // namespace uwb::zones
