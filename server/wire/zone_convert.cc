#include "server/wire/zone_convert.h"

#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"

namespace uwb::wire {

absl::StatusOr<zones::Zone> ZoneFromProto(const v1::Zone& p) {
  if (p.created_ns() != 0 || p.occupant_tag_ids_size() != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("zone '", p.id(),
                     "': created_ns and occupant_tag_ids are set by the server; leave "
                     "them empty"));
  }
  // Refused before copying: a request may hold up to max-message-mb of vertices.
  if (p.polygon_size() > static_cast<int>(zones::kMaxVertices)) {
    return absl::InvalidArgumentError(absl::StrCat("zone '", p.id(), "': polygon has ",
                                                   p.polygon_size(), " vertices; 3 to ",
                                                   zones::kMaxVertices, " are accepted"));
  }
  zones::Zone z;
  z.id = p.id();
  for (const v1::Vertex& v : p.polygon()) z.polygon.push_back({v.x_m(), v.y_m()});
  if (p.has_z_min_m()) z.z_min_m = p.z_min_m();
  if (p.has_z_max_m()) z.z_max_m = p.z_max_m();
  UWB_RETURN_IF_ERROR(zones::ValidateZone(z));
  return z;
}

void ZoneToProto(const zones::ZoneRecord& zone, v1::Zone* p) {
  p->set_id(zone.zone.id);
  for (const zones::Vertex& v : zone.zone.polygon) {
    v1::Vertex* out = p->add_polygon();
    out->set_x_m(v.x_m);
    out->set_y_m(v.y_m);
  }
  if (zone.zone.z_min_m) p->set_z_min_m(*zone.zone.z_min_m);
  if (zone.zone.z_max_m) p->set_z_max_m(*zone.zone.z_max_m);
  p->set_created_ns(zone.created_ns);
  for (const std::string& tag : zone.occupants) p->add_occupant_tag_ids(tag);
}

void ZoneEventToProto(const zones::ZoneEvent& e, v1::ZoneEvent* p) {
  p->set_id(e.id);
  p->set_zone_id(e.zone);
  p->set_tag_id(e.tag);
  p->set_kind(e.kind == zones::EventKind::kEnter ? v1::ZONE_EVENT_KIND_ENTER
                                                 : v1::ZONE_EVENT_KIND_EXIT);
  p->set_time_ns(e.time_ns);
  p->set_confirmed_ns(e.confirmed_ns);
  p->mutable_position()->set_x_m(e.x_m);
  p->mutable_position()->set_y_m(e.y_m);
  p->mutable_position()->set_z_m(e.z_m);
}

}  // namespace uwb::wire
