// A stored or live position fix as the API shows it (uwb.v1.TagPosition): one conversion shared
// by the Positioning service, the HTTP push feed and MQTT, so they cannot differ. Pure;
// thread-safe.
#pragma once

#include "server/core/position_fix.h"
#include "uwb/v1/positioning.pb.h"

namespace uwb::wire {

void PositionToProto(const PositionFix& f, v1::TagPosition* p);
void TrackedToProto(const TrackedPosition& t, v1::TrackedPosition* p);

}  // namespace uwb::wire
