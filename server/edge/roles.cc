#include "server/edge/roles.h"

namespace uwb::edge {
namespace {

// Changes (the fleet, zones, calibration jobs, backups) are an operator's; reads are also a
// viewer's; gateways stream samples and read the delays they program.
const std::vector<Role> kChange = {Role::kOperator};
const std::vector<Role> kRead = {Role::kOperator, Role::kViewer};

}  // namespace

const std::vector<RpcRoles>& RoleTable() {
  static const std::vector<RpcRoles> table = {
      {"/uwb.v1.Fleet/CreateDevice", kChange},
      {"/uwb.v1.Fleet/UpdateDevice", kChange},
      {"/uwb.v1.Fleet/GetDevice", kRead},
      {"/uwb.v1.Fleet/ListDevices", kRead},
      {"/uwb.v1.Fleet/DeleteDevice", kChange},
      {"/uwb.v1.Fleet/UpsertGateway", kChange},
      {"/uwb.v1.Fleet/GetGateway", kRead},
      {"/uwb.v1.Fleet/ListGateways", kRead},
      {"/uwb.v1.Fleet/CreateZone", kChange},
      {"/uwb.v1.Fleet/ListZones", kRead},
      {"/uwb.v1.Fleet/DeleteZone", kChange},
      {"/uwb.v1.Fleet/ListZoneEvents", kRead},
      {"/uwb.v1.Fleet/WatchZoneEvents", kRead},
      {"/uwb.v1.Positioning/GetLatest", kRead},
      {"/uwb.v1.Positioning/ListLatest", kRead},
      {"/uwb.v1.Positioning/GetTrack", kRead},
      {"/uwb.v1.Positioning/WatchPositions", kRead},
      {"/uwb.v1.Calibration/StartCalibration", kChange},
      {"/uwb.v1.Calibration/GetJob", kRead},
      {"/uwb.v1.Calibration/ListJobs", kRead},
      {"/uwb.v1.Calibration/WatchJob", kRead},
      {"/uwb.v1.Calibration/CancelJob", kChange},
      {"/uwb.v1.Calibration/ActivateCalibration", kChange},
      {"/uwb.v1.Calibration/GetDeviceConfig", {Role::kOperator, Role::kViewer, Role::kGateway}},
      {"/uwb.v1.Ingest/StreamSamples", {Role::kGateway, Role::kOperator}},
      {"/uwb.v1.Admin/Backup", kChange},
  };
  return table;
}

const std::vector<Role>* RolesFor(std::string_view method) {
  for (const RpcRoles& row : RoleTable()) {
    if (row.method == method) return &row.roles;
  }
  return nullptr;
}

}  // namespace uwb::edge
