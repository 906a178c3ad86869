// The fleet as the domain sees it: devices (anchors at surveyed positions, mobile tags), their
// programmed antenna delays, and the gateways that report their ranging. Persisted by
// storage/fleet.h, shown by the API through server/wire. Plain values; thread-compatible.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include "absl/status/statusor.h"

namespace uwb {

enum class DeviceRole { kAnchor, kTag };
std::string DeviceRoleName(DeviceRole role);  // "anchor" | "tag"
absl::StatusOr<DeviceRole> ParseDeviceRole(const std::string& name);

struct Position3 {
  double x_m = 0, y_m = 0, z_m = 0;
  friend bool operator==(const Position3&, const Position3&) = default;
};

struct Device {
  std::string id;  // non-empty, as gateways report it
  DeviceRole role = DeviceRole::kAnchor;
  std::optional<Position3> position;  // site frame, metres; anchors are surveyed
  // Total delay T_d = T_tx + T_rx currently programmed (registers hold T_d / 2), in ticks.
  std::optional<double> antenna_delay_ticks;
  std::map<std::string, std::string> metadata;
  int64_t created_ns = 0;  // set by the store (its clock); ignored on upsert
  int64_t updated_ns = 0;
  friend bool operator==(const Device&, const Device&) = default;
};

struct Gateway {
  std::string id;
  std::string description;
  int64_t created_ns = 0;               // first upsert or first batch
  std::optional<int64_t> last_seen_ns;  // store clock at its latest committed batch
  friend bool operator==(const Gateway&, const Gateway&) = default;
};

}  // namespace uwb
