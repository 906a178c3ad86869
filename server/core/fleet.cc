#include "server/core/fleet.h"

#include "absl/strings/str_cat.h"

namespace uwb {

std::string DeviceRoleName(DeviceRole role) {
  return role == DeviceRole::kAnchor ? "anchor" : "tag";
}

absl::StatusOr<DeviceRole> ParseDeviceRole(const std::string& name) {
  if (name == "anchor") return DeviceRole::kAnchor;
  if (name == "tag") return DeviceRole::kTag;
  return absl::InvalidArgumentError(
      absl::StrCat("device role = '", name, "' is not accepted; expected 'anchor' or 'tag'"));
}

}  // namespace uwb
