// The Fleet gRPC service: thin handlers over the store's registry. Writes need `operator`,
// reads `operator` or `viewer`. The zone RPCs are in zone_service.cc. Thread-safe (the store is).
#pragma once

#include "server/edge/auth.h"
#include "server/edge/stream_limits.h"
#include "server/live/position_tracker.h"
#include "server/zones/zone_monitor.h"
#include "storage/store.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb::rpc {

class FleetService final : public v1::Fleet::Service {
 public:
  // `tracker` (may be null) is told when devices change, so live positions use them at once;
  // `zones` (may be null: no zone watches) reloads when zones change and feeds WatchZoneEvents,
  // each of which holds a slot of `limits` (null: unlimited).
  FleetService(storage::Store& store, const edge::Authorizer& auth,
               live::PositionTracker* tracker = nullptr, zones::ZoneMonitor* zones = nullptr,
               edge::StreamLimits* limits = nullptr)
      : store_(store), auth_(auth), tracker_(tracker), zones_(zones), limits_(limits) {}

  grpc::Status CreateDevice(grpc::ServerContext* context, const v1::CreateDeviceRequest* request,
                            v1::Device* response) override;
  grpc::Status UpdateDevice(grpc::ServerContext* context, const v1::UpdateDeviceRequest* request,
                            v1::Device* response) override;
  grpc::Status GetDevice(grpc::ServerContext* context, const v1::GetDeviceRequest* request,
                         v1::Device* response) override;
  grpc::Status ListDevices(grpc::ServerContext* context, const v1::ListDevicesRequest* request,
                           v1::ListDevicesResponse* response) override;
  grpc::Status DeleteDevice(grpc::ServerContext* context, const v1::DeleteDeviceRequest* request,
                            v1::DeleteDeviceResponse* response) override;
  grpc::Status UpsertGateway(grpc::ServerContext* context, const v1::UpsertGatewayRequest* request,
                             v1::Gateway* response) override;
  grpc::Status GetGateway(grpc::ServerContext* context, const v1::GetGatewayRequest* request,
                          v1::Gateway* response) override;
  grpc::Status ListGateways(grpc::ServerContext* context, const v1::ListGatewaysRequest* request,
                            v1::ListGatewaysResponse* response) override;
  // Zones (zone_service.cc).
  grpc::Status CreateZone(grpc::ServerContext* context, const v1::CreateZoneRequest* request,
                          v1::Zone* response) override;
  grpc::Status ListZones(grpc::ServerContext* context, const v1::ListZonesRequest* request,
                         v1::ListZonesResponse* response) override;
  grpc::Status DeleteZone(grpc::ServerContext* context, const v1::DeleteZoneRequest* request,
                          v1::DeleteZoneResponse* response) override;
  grpc::Status ListZoneEvents(grpc::ServerContext* context,
                              const v1::ListZoneEventsRequest* request,
                              v1::ListZoneEventsResponse* response) override;
  grpc::Status WatchZoneEvents(grpc::ServerContext* context,
                               const v1::WatchZoneEventsRequest* request,
                               grpc::ServerWriter<v1::ZoneEvent>* writer) override;

 private:
  absl::Status WriteDevice(const grpc::ServerContext& context, const v1::Device& device,
                           bool must_exist, v1::Device* response);

  void FleetChanged() {
    if (tracker_ != nullptr) tracker_->Invalidate();
  }

  storage::Store& store_;
  const edge::Authorizer& auth_;
  live::PositionTracker* tracker_;
  zones::ZoneMonitor* zones_;
  edge::StreamLimits* limits_;
};

}  // namespace uwb::rpc
