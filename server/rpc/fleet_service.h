// The Fleet gRPC service: thin handlers over the store's registry. Writes need `operator`,
// reads `operator` or `viewer`. Thread-safe (the store is).
#pragma once

#include "server/live/position_tracker.h"
#include "server/rpc/auth.h"
#include "storage/store.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb::rpc {

class FleetService final : public v1::Fleet::Service {
 public:
  // `tracker` (may be null) is told when devices change, so live positions use them at once.
  FleetService(storage::Store& store, const Authorizer& auth,
               live::PositionTracker* tracker = nullptr)
      : store_(store), auth_(auth), tracker_(tracker) {}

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

 private:
  absl::Status WriteDevice(const grpc::ServerContext& context, const v1::Device& device,
                           bool must_exist, v1::Device* response);

  void FleetChanged() {
    if (tracker_ != nullptr) tracker_->Invalidate();
  }

  storage::Store& store_;
  const Authorizer& auth_;
  live::PositionTracker* tracker_;
};

}  // namespace uwb::rpc
