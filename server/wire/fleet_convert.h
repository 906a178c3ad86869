// Fleet records between the wire (uwb.v1.Device, uwb.v1.Gateway) and the store. Validation of
// what an operator sends lives here too, so every Fleet RPC reports bad fields the same way.
// Pure functions; thread-safe.
#pragma once

#include "absl/status/statusor.h"
#include "server/core/fleet.h"
#include "uwb/v1/fleet.pb.h"

namespace uwb::wire {

// INVALID_ARGUMENT naming the field for a bad id, an unspecified role, or a non-finite position
// or delay. (Anchors may lack a position: a jig calibration needs none; positioning skips them.)
absl::StatusOr<Device> DeviceFromProto(const v1::Device& proto);
void DeviceToProto(const Device& device, v1::Device* proto);
void GatewayToProto(const Gateway& gateway, v1::Gateway* proto);

}  // namespace uwb::wire
