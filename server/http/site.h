// The site plan the live map draws under the anchors: an optional floor-plan image
// (--http-floor-plan, PNG, JPEG or SVG) placed in the site frame by the site coordinates of its
// top-left corner (--http-floor-plan-origin X,Y) and its scale (--http-floor-plan-scale, metres
// per pixel). Read once at start-up; errors name the flag, the value and what is accepted. Pure
// functions apart from reading the file; thread-safe.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/statusor.h"

namespace uwb::http {

// Larger images are refused at start-up: the plan is held in memory and sent to every browser.
inline constexpr int64_t kMaxFloorPlanBytes = 16 << 20;

struct FloorPlan {
  std::string path;          // as given, for logs
  std::string content_type;  // image/png, image/jpeg or image/svg+xml
  std::shared_ptr<const std::string> bytes;
  double origin_x_m = 0, origin_y_m = 0;  // site metres of the image's top-left corner
  double scale_m_per_px = 0;              // metres per image pixel, > 0
  int width_px = 0, height_px = 0;        // 0 when the file does not say (an SVG without size)
};

struct SiteOptions {
  std::optional<FloorPlan> floor_plan;  // none: the map draws the anchors on a plain grid
};

// "X,Y" in site metres (finite; blanks around the numbers allowed), for --http-floor-plan-origin.
absl::StatusOr<std::pair<double, double>> ParseFloorPlanOrigin(const std::string& text);

// What the image file's bytes are (PNG, JPEG or SVG by their first bytes) and its pixel size
// where the file states it; INVALID_ARGUMENT naming --http-floor-plan otherwise.
absl::Status DescribeFloorPlan(const std::string& bytes, FloorPlan* plan);

// Reads and checks the image at `path` (at most kMaxFloorPlanBytes) and places it.
absl::StatusOr<FloorPlan> LoadFloorPlan(const std::string& path, double origin_x_m,
                                        double origin_y_m, double scale_m_per_px);

// The JSON of GET /api/v1/site: {"floor_plan": false} or the plan's placement and its URL.
std::string SiteJson(const SiteOptions& site);

}  // namespace uwb::http
