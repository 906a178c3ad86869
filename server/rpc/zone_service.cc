// The zone RPCs of the Fleet service: thin handlers over the store's zones and the zone monitor.
#include <limits>
#include <set>

#include "absl/strings/str_cat.h"
#include "server/core/sample_validation.h"
#include "server/rpc/fleet_service.h"
#include "server/rpc/paging.h"
#include "server/util/log.h"
#include "server/wire/status.h"
#include "server/wire/zone_convert.h"

namespace uwb::rpc {
namespace {

// An optional filter id (empty: all) or a required one.
absl::Status CheckZoneOrTagId(const char* field, const std::string& id, bool optional) {
  if (optional && id.empty()) return absl::OkStatus();
  if (auto problem = DeviceIdProblem(id)) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", *problem));
  }
  return absl::OkStatus();
}

}  // namespace

grpc::Status FleetService::CreateZone(grpc::ServerContext* context,
                                      const v1::CreateZoneRequest* request, v1::Zone* response) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<zones::Zone> zone = wire::ZoneFromProto(request->zone());
  if (!zone.ok()) return wire::ToGrpcStatus(zone.status());
  absl::StatusOr<zones::ZoneRecord> stored = store_.zones().CreateZone(*zone);
  if (!stored.ok()) return wire::ToGrpcStatus(stored.status());
  // Stored even when the reload fails: the monitor then keeps its zones and says so (logged,
  // counted), and the caller learns it from the error.
  if (zones_ != nullptr) {
    if (absl::Status s = zones_->Reload(); !s.ok()) return wire::ToGrpcStatus(s);
  }
  Log(LogLevel::kInfo, "zones.created",
      {{"zone", zone->id}, {"vertices", zone->polygon.size()}, {"by", who->name}});
  wire::ZoneToProto(*stored, response);
  return grpc::Status::OK;
}

grpc::Status FleetService::ListZones(grpc::ServerContext* context,
                                     const v1::ListZonesRequest* request,
                                     v1::ListZonesResponse* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<int64_t> limit = PageLimit(request->limit(), kMaxZonePage);
  if (!limit.ok()) return wire::ToGrpcStatus(limit.status());
  absl::StatusOr<std::string> after = ParseZonePageToken(request->page_token());
  if (!after.ok()) return wire::ToGrpcStatus(after.status());
  absl::StatusOr<storage::ZonePage> page = store_.zones().ReadZonePage(*after, *limit);
  if (!page.ok()) return wire::ToGrpcStatus(page.status());
  int64_t vertices = 0;
  for (const zones::ZoneRecord& z : page->zones) {
    vertices += static_cast<int64_t>(z.zone.polygon.size());
    if (response->zones_size() > 0 && vertices > kMaxZonePageVertices) {
      // The page ends before this zone; the next one starts with it.
      response->set_next_page_token(ZonePageToken(response->zones().rbegin()->id()));
      return grpc::Status::OK;
    }
    wire::ZoneToProto(z, response->add_zones());
  }
  if (page->next_after) response->set_next_page_token(ZonePageToken(*page->next_after));
  return grpc::Status::OK;
}

grpc::Status FleetService::DeleteZone(grpc::ServerContext* context,
                                      const v1::DeleteZoneRequest* request,
                                      v1::DeleteZoneResponse*) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  if (auto s = CheckZoneOrTagId("id", request->id(), false); !s.ok()) return wire::ToGrpcStatus(s);
  if (auto s = store_.zones().DeleteZone(request->id()); !s.ok()) return wire::ToGrpcStatus(s);
  if (zones_ != nullptr) {
    if (absl::Status s = zones_->Reload(); !s.ok()) return wire::ToGrpcStatus(s);
  }
  Log(LogLevel::kInfo, "zones.deleted", {{"zone", request->id()}, {"by", who->name}});
  return grpc::Status::OK;
}

grpc::Status FleetService::ListZoneEvents(grpc::ServerContext* context,
                                          const v1::ListZoneEventsRequest* request,
                                          v1::ListZoneEventsResponse* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  if (auto s = CheckZoneOrTagId("zone_id", request->zone_id(), true); !s.ok())
    return wire::ToGrpcStatus(s);
  if (auto s = CheckZoneOrTagId("tag_id", request->tag_id(), true); !s.ok())
    return wire::ToGrpcStatus(s);
  if (request->from_ns() != 0 && request->to_ns() != 0 && request->from_ns() >= request->to_ns()) {
    return wire::ToGrpcStatus(absl::InvalidArgumentError(
        absl::StrCat("from_ns = ", request->from_ns(), ", to_ns = ", request->to_ns(),
                     " is not accepted; expected from_ns < to_ns (0 = unbounded)")));
  }
  absl::StatusOr<int64_t> limit = PageLimit(request->limit(), kMaxZoneEventPage);
  if (!limit.ok()) return wire::ToGrpcStatus(limit.status());
  absl::StatusOr<std::optional<std::pair<int64_t, int64_t>>> after =
      ParsePairPageToken(PageKind::kZoneEvents, request->page_token());
  if (!after.ok()) return wire::ToGrpcStatus(after.status());
  storage::ZoneEventQuery query;
  query.zone = request->zone_id();
  query.tag = request->tag_id();
  if (request->from_ns() != 0) query.from_ns = request->from_ns();
  if (request->to_ns() != 0) query.to_ns = request->to_ns();
  query.limit = *limit + 1;  // one more: whether more events follow
  query.after = *after;
  absl::StatusOr<std::vector<zones::ZoneEvent>> events = store_.zones().ListEvents(query);
  if (!events.ok()) return wire::ToGrpcStatus(events.status());
  if (static_cast<int64_t>(events->size()) > *limit) {
    events->resize(static_cast<size_t>(*limit));
    response->set_next_page_token(
        PairPageToken(PageKind::kZoneEvents, events->back().time_ns, events->back().id));
  }
  for (const zones::ZoneEvent& e : *events) wire::ZoneEventToProto(e, response->add_events());
  return grpc::Status::OK;
}

grpc::Status FleetService::WatchZoneEvents(grpc::ServerContext* context,
                                           const v1::WatchZoneEventsRequest* request,
                                           grpc::ServerWriter<v1::ZoneEvent>* writer) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  for (const std::string& id : request->zone_ids()) {
    if (auto s = CheckZoneOrTagId("zone_ids", id, false); !s.ok()) return wire::ToGrpcStatus(s);
  }
  for (const std::string& id : request->tag_ids()) {
    if (auto s = CheckZoneOrTagId("tag_ids", id, false); !s.ok()) return wire::ToGrpcStatus(s);
  }
  if (zones_ == nullptr) {
    return wire::ToGrpcStatus(
        absl::UnavailableError("zone events are not monitored on this server"));
  }
  // The cursor is placed before the slot is taken, so a watch counted as open already sees
  // every later event (tests wait on the count).
  uint64_t cursor = std::numeric_limits<uint64_t>::max();  // only events from now on
  zones_->WaitForEvents(&cursor, std::chrono::milliseconds(0));
  absl::StatusOr<edge::StreamLimits::Slot> slot;
  if (limits_ != nullptr) {
    slot = limits_->Acquire(who->role, edge::StreamClient(*who, auth_.enabled(), context->peer()),
                            "this zone event watch");
    if (!slot.ok()) return wire::ToGrpcStatus(slot.status());
  }
  const std::set<std::string> zone_filter(request->zone_ids().begin(), request->zone_ids().end());
  const std::set<std::string> tag_filter(request->tag_ids().begin(), request->tag_ids().end());
  Log(LogLevel::kDebug, "zones.watch_started", {{"by", who->name}});
  int64_t skipped_total = 0;
  while (!context->IsCancelled()) {
    if (zones_->stopped()) return grpc::Status::OK;  // server shutting down
    int64_t skipped = 0;
    for (const zones::ZoneEvent& e :
         zones_->WaitForEvents(&cursor, std::chrono::milliseconds(200), &skipped)) {
      if (!zone_filter.empty() && !zone_filter.count(e.zone)) continue;
      if (!tag_filter.empty() && !tag_filter.count(e.tag)) continue;
      v1::ZoneEvent p;
      wire::ZoneEventToProto(e, &p);
      if (!writer->Write(p)) return grpc::Status::OK;
    }
    if (skipped > 0) {
      skipped_total += skipped;
      Log(LogLevel::kWarning, "zones.watcher_skipped",
          {{"events", skipped},
           {"total", skipped_total},
           {"watcher", who->name},
           {"why", "the watcher read slower than events came; they remain in ListZoneEvents"}});
    }
  }
  return grpc::Status(grpc::StatusCode::CANCELLED, "the watcher went away");
}

}  // namespace uwb::rpc
