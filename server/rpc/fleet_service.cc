#include "server/rpc/fleet_service.h"

#include "absl/strings/str_cat.h"
#include "server/core/sample_validation.h"
#include "server/core/status_macros.h"
#include "server/rpc/paging.h"
#include "server/util/log.h"
#include "server/wire/fleet_convert.h"
#include "server/wire/status.h"

namespace uwb::rpc {
namespace {

absl::Status CheckId(const char* field, const std::string& id) {
  if (auto problem = DeviceIdProblem(id)) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", *problem));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status FleetService::WriteDevice(const grpc::ServerContext& context, const v1::Device& device,
                                       bool must_exist, v1::Device* response) {
  UWB_ASSIGN_OR_RETURN(edge::Principal who, auth_.Authorize(context));
  UWB_ASSIGN_OR_RETURN(Device d, wire::DeviceFromProto(device));
  UWB_ASSIGN_OR_RETURN(
      Device stored, must_exist ? store_.fleet().UpdateDevice(d) : store_.fleet().CreateDevice(d));
  FleetChanged();
  Log(LogLevel::kInfo, must_exist ? "fleet.device_updated" : "fleet.device_created",
      {{"device", d.id}, {"role", DeviceRoleName(d.role)}, {"by", who.name}});
  wire::DeviceToProto(stored, response);
  return absl::OkStatus();
}

grpc::Status FleetService::CreateDevice(grpc::ServerContext* context,
                                        const v1::CreateDeviceRequest* request,
                                        v1::Device* response) {
  return wire::ToGrpcStatus(WriteDevice(*context, request->device(), false, response));
}

grpc::Status FleetService::UpdateDevice(grpc::ServerContext* context,
                                        const v1::UpdateDeviceRequest* request,
                                        v1::Device* response) {
  return wire::ToGrpcStatus(WriteDevice(*context, request->device(), true, response));
}

grpc::Status FleetService::GetDevice(grpc::ServerContext* context,
                                     const v1::GetDeviceRequest* request, v1::Device* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  if (auto s = CheckId("id", request->id()); !s.ok()) return wire::ToGrpcStatus(s);
  absl::StatusOr<Device> d = store_.fleet().GetDevice(request->id());
  if (!d.ok()) return wire::ToGrpcStatus(d.status());
  wire::DeviceToProto(*d, response);
  return grpc::Status::OK;
}

grpc::Status FleetService::ListDevices(grpc::ServerContext* context,
                                       const v1::ListDevicesRequest* request,
                                       v1::ListDevicesResponse* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  std::optional<DeviceRole> role;
  if (request->role() == v1::DEVICE_ROLE_ANCHOR) role = DeviceRole::kAnchor;
  if (request->role() == v1::DEVICE_ROLE_TAG) role = DeviceRole::kTag;
  absl::StatusOr<std::vector<Device>> devices = store_.fleet().ListDevices(role);
  if (!devices.ok()) return wire::ToGrpcStatus(devices.status());
  absl::StatusOr<std::vector<Device>> page = PageById(
      *std::move(devices), [](const Device& d) -> const std::string& { return d.id; },
      PageKind::kDevices, request->page_token(), request->limit(), kMaxDevicePage,
      response->mutable_next_page_token());
  if (!page.ok()) return wire::ToGrpcStatus(page.status());
  for (const Device& d : *page) wire::DeviceToProto(d, response->add_devices());
  return grpc::Status::OK;
}

grpc::Status FleetService::DeleteDevice(grpc::ServerContext* context,
                                        const v1::DeleteDeviceRequest* request,
                                        v1::DeleteDeviceResponse*) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  if (auto s = CheckId("id", request->id()); !s.ok()) return wire::ToGrpcStatus(s);
  if (auto s = store_.fleet().DeleteDevice(request->id()); !s.ok()) return wire::ToGrpcStatus(s);
  FleetChanged();
  Log(LogLevel::kInfo, "fleet.device_deleted", {{"device", request->id()}, {"by", who->name}});
  return grpc::Status::OK;
}

grpc::Status FleetService::UpsertGateway(grpc::ServerContext* context,
                                         const v1::UpsertGatewayRequest* request,
                                         v1::Gateway* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  const v1::Gateway& g = request->gateway();
  if (auto s = CheckId("gateway.id", g.id()); !s.ok()) return wire::ToGrpcStatus(s);
  absl::StatusOr<Gateway> stored = store_.fleet().UpsertGateway(g.id(), g.description());
  if (!stored.ok()) return wire::ToGrpcStatus(stored.status());
  wire::GatewayToProto(*stored, response);
  return grpc::Status::OK;
}

grpc::Status FleetService::GetGateway(grpc::ServerContext* context,
                                      const v1::GetGatewayRequest* request, v1::Gateway* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  if (auto s = CheckId("id", request->id()); !s.ok()) return wire::ToGrpcStatus(s);
  absl::StatusOr<Gateway> g = store_.fleet().GetGateway(request->id());
  if (!g.ok()) return wire::ToGrpcStatus(g.status());
  wire::GatewayToProto(*g, response);
  return grpc::Status::OK;
}

grpc::Status FleetService::ListGateways(grpc::ServerContext* context,
                                        const v1::ListGatewaysRequest* request,
                                        v1::ListGatewaysResponse* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<std::vector<Gateway>> gateways = store_.fleet().ListGateways();
  if (!gateways.ok()) return wire::ToGrpcStatus(gateways.status());
  absl::StatusOr<std::vector<Gateway>> page = PageById(
      *std::move(gateways), [](const Gateway& g) -> const std::string& { return g.id; },
      PageKind::kGateways, request->page_token(), request->limit(), kMaxDevicePage,
      response->mutable_next_page_token());
  if (!page.ok()) return wire::ToGrpcStatus(page.status());
  for (const Gateway& g : *page) wire::GatewayToProto(g, response->add_gateways());
  return grpc::Status::OK;
}

}  // namespace uwb::rpc
