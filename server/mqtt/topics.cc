#include "server/mqtt/topics.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "server/core/printable.h"

namespace uwb::mqtt {
namespace {

constexpr size_t kMaxLevel = 128;

}  // namespace

absl::Status ValidateTopicLevel(const std::string& field, const std::string& value) {
  auto refuse = [&](const std::string& why) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": '", Printable(value), "' is not accepted (", why,
                     "); use 1-128 characters without '/', '+', '#' or control characters, "
                     "e.g. site-a"));
  };
  if (value.empty()) return refuse("empty");
  if (value.size() > kMaxLevel) return refuse(absl::StrCat(value.size(), " characters"));
  // MQTT topics are UTF-8 without control characters (the broker library refuses the others).
  if (!IsValidUtf8(value)) return refuse("not UTF-8");
  for (size_t k = 0; k < value.size(); ++k) {
    const auto c = static_cast<unsigned char>(value[k]);
    if (c == '/') return refuse("'/' would add a topic level");
    if (c == '+' || c == '#') return refuse("'+' and '#' are MQTT wildcards");
    if (c < 0x20 || c == 0x7f) return refuse(absl::StrCat("a control character at byte ", k));
  }
  return absl::OkStatus();
}

absl::Status ValidateTopicPrefix(const std::string& field, const std::string& value) {
  if (value.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        field,
        ": '' is not accepted; use one or more topic levels separated by '/', e.g. uwb "
        "or acme/rtls"));
  }
  for (absl::string_view level : absl::StrSplit(value, '/')) {
    absl::Status s = ValidateTopicLevel(field, std::string(level));
    if (!s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ": '", value, "' is not accepted: level '", std::string(level),
          "' is empty or holds '+', '#' or NUL; use levels separated by single '/', e.g. "
          "acme/rtls"));
    }
  }
  return absl::OkStatus();
}

Topics::Topics(std::string prefix, std::string site)
    : root_(absl::StrCat(prefix, "/", site)), site_(std::move(site)) {}

std::string Topics::Location(const std::string& tag) const {
  return absl::StrCat(root_, "/tags/", tag, "/location");
}
std::string Topics::ZoneEvents(const std::string& zone) const {
  return absl::StrCat(root_, "/zones/", zone, "/events");
}
std::string Topics::CalibrationActive() const { return absl::StrCat(root_, "/calibration/active"); }
std::string Topics::Status() const { return absl::StrCat(root_, "/server/status"); }
std::string Topics::Stats() const { return absl::StrCat(root_, "/server/stats"); }

}  // namespace uwb::mqtt
