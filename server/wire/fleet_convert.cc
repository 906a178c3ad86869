#include "server/wire/fleet_convert.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "server/core/sample_validation.h"

namespace uwb::wire {

absl::StatusOr<Device> DeviceFromProto(const v1::Device& p) {
  if (auto problem = DeviceIdProblem(p.id())) {
    return absl::InvalidArgumentError(absl::StrCat("device.id: ", *problem));
  }
  Device d;
  d.id = p.id();
  switch (p.role()) {
    case v1::DEVICE_ROLE_ANCHOR:
      d.role = DeviceRole::kAnchor;
      break;
    case v1::DEVICE_ROLE_TAG:
      d.role = DeviceRole::kTag;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("device.role: ", v1::DeviceRole_Name(p.role()),
                       " is not accepted; use DEVICE_ROLE_ANCHOR or DEVICE_ROLE_TAG"));
  }
  if (p.has_position()) {
    const v1::Point& q = p.position();
    for (double v : {q.x_m(), q.y_m(), q.z_m()}) {
      if (!std::isfinite(v) || std::abs(v) > 1e6) {
        return absl::InvalidArgumentError(
            absl::StrCat("device.position: (", q.x_m(), ", ", q.y_m(), ", ", q.z_m(),
                         ") is not accepted; coordinates must be finite metres within +-1000 km"));
      }
    }
    d.position = Position3{q.x_m(), q.y_m(), q.z_m()};
  }
  if (p.has_delay_ticks()) {
    const double delay = p.delay_ticks();
    if (!std::isfinite(delay) || delay < 0 || delay > 2 * 65535.0) {
      return absl::InvalidArgumentError(
          absl::StrCat("device.delay_ticks: ", delay,
                       " is not accepted; the total delay is 0 to 131070 ticks (2 x 16-bit "
                       "register)"));
    }
    d.antenna_delay_ticks = delay;
  }
  for (const auto& [key, value] : p.metadata()) d.metadata[key] = value;
  return d;
}

void DeviceToProto(const Device& d, v1::Device* p) {
  p->set_id(d.id);
  p->set_role(d.role == DeviceRole::kAnchor ? v1::DEVICE_ROLE_ANCHOR : v1::DEVICE_ROLE_TAG);
  if (d.position) {
    p->mutable_position()->set_x_m(d.position->x_m);
    p->mutable_position()->set_y_m(d.position->y_m);
    p->mutable_position()->set_z_m(d.position->z_m);
  }
  if (d.antenna_delay_ticks) p->set_delay_ticks(*d.antenna_delay_ticks);
  for (const auto& [key, value] : d.metadata) (*p->mutable_metadata())[key] = value;
  p->set_created_ns(d.created_ns);
  p->set_updated_ns(d.updated_ns);
}

void GatewayToProto(const Gateway& g, v1::Gateway* p) {
  p->set_id(g.id);
  p->set_description(g.description);
  p->set_last_seen_ns(g.last_seen_ns.value_or(0));
}

}  // namespace uwb::wire
