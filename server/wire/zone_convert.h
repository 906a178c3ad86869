// Zones between the wire (uwb.v1.Zone, uwb.v1.ZoneEvent) and the core / store types, with the
// validation of what an operator sends, so every zone RPC reports a bad field the same way.
// Pure functions; thread-safe.
#pragma once

#include "absl/status/statusor.h"
#include "server/core/zones/occupancy.h"
#include "uwb/v1/zones.pb.h"

namespace uwb::wire {

// INVALID_ARGUMENT naming the field for anything zones::ValidateZone refuses, or for
// server-set fields (created_ns, occupant_tag_ids) given by the client.
absl::StatusOr<zones::Zone> ZoneFromProto(const v1::Zone& proto);
void ZoneToProto(const zones::ZoneRecord& zone, v1::Zone* proto);
void ZoneEventToProto(const zones::ZoneEvent& event, v1::ZoneEvent* proto);

}  // namespace uwb::wire
