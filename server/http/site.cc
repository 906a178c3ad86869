#include "server/http/site.h"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <regex>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "server/http/json.h"

namespace uwb::http {
namespace {

constexpr char kFlag[] = "--http-floor-plan";

absl::Status Refused(const std::string& why) {
  return absl::InvalidArgumentError(absl::StrCat(kFlag, ": ", why));
}

uint32_t BigEndian(const std::string& b, size_t at, int bytes) {
  uint32_t v = 0;
  for (int k = 0; k < bytes; ++k) v = (v << 8) | static_cast<unsigned char>(b[at + k]);
  return v;
}

absl::Status DescribePng(const std::string& b, FloorPlan* plan) {
  // The signature, then the IHDR chunk (length, type, width, height) comes first by the spec.
  if (b.size() < 24 || b.compare(12, 4, "IHDR") != 0) {
    return Refused("the PNG file has no IHDR header (truncated or not a PNG)");
  }
  plan->content_type = "image/png";
  plan->width_px = static_cast<int>(BigEndian(b, 16, 4));
  plan->height_px = static_cast<int>(BigEndian(b, 20, 4));
  return absl::OkStatus();
}

absl::Status DescribeJpeg(const std::string& b, FloorPlan* plan) {
  // Walk the marker segments to the frame header (SOF0..SOF15 but DHT, JPG and DAC), which
  // holds the height and width.
  size_t at = 2;
  while (at + 4 <= b.size()) {
    if (static_cast<unsigned char>(b[at]) != 0xFF) break;
    const unsigned char marker = static_cast<unsigned char>(b[at + 1]);
    if (marker == 0xFF) {  // fill byte
      ++at;
      continue;
    }
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) {  // no length field
      at += 2;
      continue;
    }
    const uint32_t length = BigEndian(b, at + 2, 2);
    const bool frame =
        marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (frame) {
      if (at + 9 > b.size()) break;
      plan->content_type = "image/jpeg";
      plan->height_px = static_cast<int>(BigEndian(b, at + 5, 2));
      plan->width_px = static_cast<int>(BigEndian(b, at + 7, 2));
      return absl::OkStatus();
    }
    if (marker == 0xDA || length < 2) break;  // image data before any frame header
    at += 2 + length;
  }
  return Refused("the JPEG file has no frame header (truncated or not a JPEG)");
}

// A length attribute of the root element in pixels ("800", "800px"); 0 for other units.
int SvgPixels(const std::string& tag, const char* attribute) {
  const std::regex re(
      absl::StrCat("\\s", attribute, "\\s*=\\s*[\"']\\s*([0-9.]+)\\s*(px)?\\s*[\"']"));
  std::smatch m;
  double v = 0;
  if (std::regex_search(tag, m, re) && absl::SimpleAtod(m[1].str(), &v) && v > 0 && v < 1e6) {
    return static_cast<int>(std::lround(v));
  }
  return 0;
}

absl::Status DescribeSvg(const std::string& b, FloorPlan* plan) {
  const size_t open = b.find("<svg");
  const size_t close = open == std::string::npos ? open : b.find('>', open);
  if (close == std::string::npos) return Refused("the SVG file has no <svg> element");
  const std::string tag = b.substr(open, close - open);
  plan->content_type = "image/svg+xml";
  plan->width_px = SvgPixels(tag, "width");
  plan->height_px = SvgPixels(tag, "height");
  if (plan->width_px == 0 || plan->height_px == 0) {
    // Without a size in pixels the viewBox's user units are what a browser draws as pixels.
    const std::regex view_box(
        R"re(\sviewBox\s*=\s*["']\s*[-0-9.eE]+[\s,]+[-0-9.eE]+[\s,]+([0-9.eE]+)[\s,]+([0-9.eE]+)\s*["'])re");
    std::smatch m;
    double w = 0, h = 0;
    if (std::regex_search(tag, m, view_box) && absl::SimpleAtod(m[1].str(), &w) &&
        absl::SimpleAtod(m[2].str(), &h) && w > 0 && h > 0 && w < 1e6 && h < 1e6) {
      plan->width_px = static_cast<int>(std::lround(w));
      plan->height_px = static_cast<int>(std::lround(h));
    } else {
      plan->width_px = plan->height_px = 0;  // the browser measures it
    }
  }
  return absl::OkStatus();
}

std::string Number(double v) { return absl::StrFormat("%.10g", v); }

}  // namespace

absl::StatusOr<std::pair<double, double>> ParseFloorPlanOrigin(const std::string& text) {
  const std::vector<std::string> parts = absl::StrSplit(text, ',');
  double x = 0, y = 0;
  if (parts.size() != 2 || !absl::SimpleAtod(absl::StripAsciiWhitespace(parts[0]), &x) ||
      !absl::SimpleAtod(absl::StripAsciiWhitespace(parts[1]), &y) || !std::isfinite(x) ||
      !std::isfinite(y)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--http-floor-plan-origin: '", text,
        "' is not accepted; give X,Y: the site coordinates in metres of the image's top-left "
        "corner, e.g. -2.5,18"));
  }
  return std::make_pair(x, y);
}

absl::Status DescribeFloorPlan(const std::string& bytes, FloorPlan* plan) {
  if (bytes.rfind("\x89PNG\r\n\x1a\n", 0) == 0) return DescribePng(bytes, plan);
  if (bytes.rfind("\xFF\xD8\xFF", 0) == 0) return DescribeJpeg(bytes, plan);
  // SVG is text: an optional byte order mark, blanks, an XML declaration, comments.
  absl::string_view head(bytes);
  absl::ConsumePrefix(&head, "\xEF\xBB\xBF");
  head = absl::StripLeadingAsciiWhitespace(head);
  if (absl::StartsWith(head, "<svg") || absl::StartsWith(head, "<?xml") ||
      absl::StartsWith(head, "<!--") || absl::StartsWith(head, "<!DOCTYPE svg")) {
    return DescribeSvg(bytes, plan);
  }
  return Refused("the file is not a PNG, JPEG or SVG image (by its first bytes)");
}

absl::StatusOr<FloorPlan> LoadFloorPlan(const std::string& path, double origin_x_m,
                                        double origin_y_m, double scale_m_per_px) {
  if (!(scale_m_per_px > 0) || !std::isfinite(scale_m_per_px)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--http-floor-plan-scale: ", Number(scale_m_per_px),
                     " is not accepted; give the metres per image pixel, > 0 (e.g. 0.02)"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return Refused(absl::StrCat("cannot read '", path, "': ", std::strerror(errno)));
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) return Refused(absl::StrCat("cannot read '", path, "' (not a regular file?)"));
  if (size > kMaxFloorPlanBytes) {
    return Refused(absl::StrCat("'", path, "' has ", size, " bytes; at most ", kMaxFloorPlanBytes,
                                " (", kMaxFloorPlanBytes >> 20, " MiB) are accepted"));
  }
  in.seekg(0);
  std::string bytes(static_cast<size_t>(size), '\0');
  if (!in.read(bytes.data(), size)) {
    return Refused(absl::StrCat("cannot read '", path, "': ", std::strerror(errno)));
  }
  FloorPlan plan;
  plan.path = path;
  if (absl::Status s = DescribeFloorPlan(bytes, &plan); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(s.message(), " ('", path, "')"));
  }
  plan.bytes = std::make_shared<const std::string>(std::move(bytes));
  plan.origin_x_m = origin_x_m;
  plan.origin_y_m = origin_y_m;
  plan.scale_m_per_px = scale_m_per_px;
  return plan;
}

std::string SiteJson(const SiteOptions& site) {
  if (!site.floor_plan) return "{\"floor_plan\":false}";
  const FloorPlan& p = *site.floor_plan;
  return absl::StrCat("{\"floor_plan\":true,\"url\":\"/api/v1/site/floor-plan\",\"content_type\":",
                      JsonString(p.content_type), ",\"bytes\":", p.bytes->size(),
                      ",\"origin_x_m\":", Number(p.origin_x_m),
                      ",\"origin_y_m\":", Number(p.origin_y_m),
                      ",\"scale_m_per_px\":", Number(p.scale_m_per_px),
                      ",\"width_px\":", p.width_px, ",\"height_px\":", p.height_px, "}");
}

}  // namespace uwb::http
