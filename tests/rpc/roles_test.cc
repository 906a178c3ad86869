// Every RPC against every role: no token -> UNAUTHENTICATED, wrong role -> PERMISSION_DENIED,
// allowed role -> anything but those two; and that the role table and this test's calls cover
// every RPC the API's descriptors name.
#include "server/edge/roles.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "client/calibration_request.h"
#include "client/connection.h"
#include "google/protobuf/descriptor.h"
#include "gtest/gtest.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/admin.grpc.pb.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/fleet.grpc.pb.h"
#include "uwb/v1/ingest.grpc.pb.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

// A call as one role makes it; `server` is the server it goes to (its stream counts).
using Call = std::function<grpc::Status(const client::Connection&, const UwbServer& server)>;

template <typename Service, typename Request, typename Response, typename Method>
Call UnaryOf(Method method, Request request = {}) {
  return [method, request](const client::Connection& c, const UwbServer&) {
    auto stub = Service::NewStub(*client::MakeChannel(c));
    grpc::ClientContext context;
    test::ReadyCall(c, context);
    Response response;
    return ((*stub).*method)(&context, request, &response);
  };
}

template <typename Request, typename Response, typename Method>
Call Unary(Method method, Request request = {}) {
  return UnaryOf<v1::Fleet, Request, Response>(method, request);
}

template <typename Request, typename Response, typename Method>
Call Calibration(Method method, Request request = {}) {
  return UnaryOf<v1::Calibration, Request, Response>(method, request);
}

template <typename Request, typename Response, typename Method>
Call Positioning(Method method, Request request = {}) {
  return UnaryOf<v1::Positioning, Request, Response>(method, request);
}

int OpenStreams(const UwbServer& server) {
  int open = 0;
  for (edge::Role role : {edge::Role::kGateway, edge::Role::kOperator, edge::Role::kViewer}) {
    open += server.stream_limits().open(role);
  }
  return open;
}

// A watch (which sends nothing here: no fixes, no events) is allowed when the server holds
// it: then it is cancelled, and reads as OK; a refusal is returned as it came, however long it
// took. The watch before it may still hold its slot for a moment after its cancel (the server
// notices within its poll): it is waited for first, so only this watch can be counted.
template <typename Message, typename Open>
grpc::Status AllowedIfHeld(const client::Connection& c, const UwbServer& server, Open open) {
  EXPECT_TRUE(test::PollUntil([&] { return OpenStreams(server) == 0; }))
      << "an earlier stream still holds its slot";
  grpc::ClientContext context;
  test::ReadyCall(c, context);
  auto reader = open(context);
  const grpc::Status s =
      test::ReadUntilHeld<Message>(context, *reader, [&server] { return OpenStreams(server) > 0; });
  return s.error_code() == grpc::StatusCode::CANCELLED ? grpc::Status::OK : s;
}

grpc::Status WatchPositionsUntilHeld(const client::Connection& c, const UwbServer& server) {
  auto stub = v1::Positioning::NewStub(*client::MakeChannel(c));
  return AllowedIfHeld<v1::TagPosition>(
      c, server, [&](grpc::ClientContext& context) { return stub->WatchPositions(&context, {}); });
}

grpc::Status WatchZoneEventsUntilHeld(const client::Connection& c, const UwbServer& server) {
  auto stub = v1::Fleet::NewStub(*client::MakeChannel(c));
  return AllowedIfHeld<v1::ZoneEvent>(
      c, server, [&](grpc::ClientContext& context) { return stub->WatchZoneEvents(&context, {}); });
}

grpc::Status WatchMissingJob(const client::Connection& c, const UwbServer&) {
  auto stub = v1::Calibration::NewStub(*client::MakeChannel(c));
  grpc::ClientContext context;
  test::ReadyCall(c, context);
  v1::WatchJobRequest request;
  request.set_job_id(12345);
  auto reader = stub->WatchJob(&context, request);
  v1::CalibrationJob job;
  while (reader->Read(&job)) {
  }
  return reader->Finish();
}

grpc::Status StreamOneBatch(const client::Connection& c, const UwbServer&) {
  auto stub = v1::Ingest::NewStub(*client::MakeChannel(c));
  grpc::ClientContext context;
  test::ReadyCall(c, context);
  auto stream = stub->StreamSamples(&context);
  v1::SampleBatch batch;
  batch.set_gateway_id("gw-roles");
  stream->Write(batch);
  stream->WritesDone();
  v1::BatchAck ack;
  while (stream->Read(&ack)) {
  }
  return stream->Finish();
}

grpc::Status BackupToNowhere(const client::Connection& c, const UwbServer&) {
  auto stub = v1::Admin::NewStub(*client::MakeChannel(c));
  grpc::ClientContext context;
  test::ReadyCall(c, context);
  auto reader = stub->Backup(&context, {});
  v1::BackupChunk chunk;
  while (reader->Read(&chunk)) {
  }
  return reader->Finish();
}

struct Rpc {
  std::string name;
  Call call;
  bool gateway, op, viewer;  // which roles may call it
};

std::vector<Rpc> AllRpcs() {
  v1::CreateDeviceRequest create;
  create.mutable_device()->set_id("R1");
  create.mutable_device()->set_role(v1::DEVICE_ROLE_TAG);
  v1::UpdateDeviceRequest update;
  *update.mutable_device() = create.device();
  v1::GetDeviceRequest get;
  get.set_id("R1");
  v1::DeleteDeviceRequest del;
  del.set_id("nobody");
  v1::UpsertGatewayRequest upsert;
  upsert.mutable_gateway()->set_id("gw-roles");
  v1::GetGatewayRequest get_gateway;
  get_gateway.set_id("gw-roles");
  v1::StartCalibrationRequest start = *client::CalibrationRequestFromWords("best", "jig:2");
  v1::GetJobRequest get_job;
  get_job.set_job_id(12345);
  v1::CancelJobRequest cancel;
  cancel.set_job_id(12345);
  v1::ActivateCalibrationRequest activate;
  activate.set_job_id(12345);
  using S = v1::Fleet::Stub;
  using C = v1::Calibration::Stub;
  using P = v1::Positioning::Stub;
  v1::GetLatestRequest latest;
  latest.set_tag_id("T0");
  v1::GetTrackRequest track;
  track.set_tag_id("T0");
  v1::CreateZoneRequest create_zone;
  create_zone.mutable_zone()->set_id("roles");
  for (const auto& [x, y] : {std::pair{0.0, 0.0}, std::pair{1.0, 0.0}, std::pair{0.0, 1.0}}) {
    v1::Vertex* v = create_zone.mutable_zone()->add_polygon();
    v->set_x_m(x);
    v->set_y_m(y);
  }
  v1::DeleteZoneRequest delete_zone;
  delete_zone.set_id("nowhere");
  return {
      {"Positioning.GetLatest",
       Positioning<v1::GetLatestRequest, v1::TagPosition>(&P::GetLatest, latest), false, true,
       true},
      {"Positioning.ListLatest",
       Positioning<v1::ListLatestRequest, v1::ListLatestResponse>(&P::ListLatest), false, true,
       true},
      {"Positioning.GetTrack",
       Positioning<v1::GetTrackRequest, v1::GetTrackResponse>(&P::GetTrack, track), false, true,
       true},
      {"Positioning.WatchPositions", WatchPositionsUntilHeld, false, true, true},
      {"Calibration.StartCalibration",
       Calibration<v1::StartCalibrationRequest, v1::CalibrationJob>(&C::StartCalibration, start),
       false, true, false},
      {"Calibration.GetJob",
       Calibration<v1::GetJobRequest, v1::CalibrationJob>(&C::GetJob, get_job), false, true, true},
      {"Calibration.ListJobs", Calibration<v1::ListJobsRequest, v1::ListJobsResponse>(&C::ListJobs),
       false, true, true},
      {"Calibration.WatchJob", WatchMissingJob, false, true, true},
      {"Calibration.CancelJob",
       Calibration<v1::CancelJobRequest, v1::CalibrationJob>(&C::CancelJob, cancel), false, true,
       false},
      {"Calibration.ActivateCalibration",
       Calibration<v1::ActivateCalibrationRequest, v1::ActivateCalibrationResponse>(
           &C::ActivateCalibration, activate),
       false, true, false},
      {"Calibration.GetDeviceConfig",
       Calibration<v1::GetDeviceConfigRequest, v1::GetDeviceConfigResponse>(&C::GetDeviceConfig),
       true, true, true},
      {"Ingest.StreamSamples", StreamOneBatch, true, true, false},
      {"Admin.Backup", BackupToNowhere, false, true, false},
      {"Fleet.CreateDevice", Unary<v1::CreateDeviceRequest, v1::Device>(&S::CreateDevice, create),
       false, true, false},
      {"Fleet.UpdateDevice", Unary<v1::UpdateDeviceRequest, v1::Device>(&S::UpdateDevice, update),
       false, true, false},
      {"Fleet.GetDevice", Unary<v1::GetDeviceRequest, v1::Device>(&S::GetDevice, get), false, true,
       true},
      {"Fleet.ListDevices", Unary<v1::ListDevicesRequest, v1::ListDevicesResponse>(&S::ListDevices),
       false, true, true},
      {"Fleet.DeleteDevice",
       Unary<v1::DeleteDeviceRequest, v1::DeleteDeviceResponse>(&S::DeleteDevice, del), false, true,
       false},
      {"Fleet.UpsertGateway",
       Unary<v1::UpsertGatewayRequest, v1::Gateway>(&S::UpsertGateway, upsert), false, true, false},
      {"Fleet.GetGateway", Unary<v1::GetGatewayRequest, v1::Gateway>(&S::GetGateway, get_gateway),
       false, true, true},
      {"Fleet.ListGateways",
       Unary<v1::ListGatewaysRequest, v1::ListGatewaysResponse>(&S::ListGateways), false, true,
       true},
      {"Fleet.CreateZone", Unary<v1::CreateZoneRequest, v1::Zone>(&S::CreateZone, create_zone),
       false, true, false},
      {"Fleet.ListZones", Unary<v1::ListZonesRequest, v1::ListZonesResponse>(&S::ListZones), false,
       true, true},
      {"Fleet.DeleteZone",
       Unary<v1::DeleteZoneRequest, v1::DeleteZoneResponse>(&S::DeleteZone, delete_zone), false,
       true, false},
      {"Fleet.ListZoneEvents",
       Unary<v1::ListZoneEventsRequest, v1::ListZoneEventsResponse>(&S::ListZoneEvents), false,
       true, true},
      {"Fleet.WatchZoneEvents", WatchZoneEventsUntilHeld, false, true, true},
  };
}

TEST(RolesTest, EveryRpcAgainstEveryRole) {
  test::TempDir dir("roles");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  for (const Rpc& rpc : AllRpcs()) {
    SCOPED_TRACE(rpc.name);
    const auto no_token = rpc.call(test::ConnectionTo(*server, ""), *server);
    EXPECT_EQ(no_token.error_code(), grpc::StatusCode::UNAUTHENTICATED) << no_token.error_message();
    const auto wrong = rpc.call(test::ConnectionTo(*server, "not-a-token-at-all-xxxx"), *server);
    EXPECT_EQ(wrong.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    const struct {
      const char* token;
      bool allowed;
    } roles[] = {{test::kGatewayToken, rpc.gateway},
                 {test::kOperatorToken, rpc.op},
                 {test::kViewerToken, rpc.viewer}};
    for (const auto& role : roles) {
      SCOPED_TRACE(role.token);
      const grpc::Status s = rpc.call(test::ConnectionTo(*server, role.token), *server);
      if (role.allowed) {
        EXPECT_NE(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << s.error_message();
        EXPECT_NE(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << s.error_message();
      } else {
        EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << s.error_message();
      }
    }
  }
}

// Every RPC of every service in the public API (each .proto of proto/uwb/v1, read from the
// tree, so a new file counts too), from the services' descriptors: it has a row in the role
// table the server authorizes by, and a call in AllRpcs() above, so EveryRpcAgainstEveryRole
// checks it; and the table names no RPC that does not exist.
TEST(RolesTest, TheRoleTableAndThisTestCoverEveryRpcOfTheApi) {
  const google::protobuf::DescriptorPool& pool =
      *google::protobuf::DescriptorPool::generated_pool();
  std::set<std::string> api;
  for (const auto& entry : std::filesystem::directory_iterator(UWB_PROTO_V1_DIR)) {
    if (entry.path().extension() != ".proto") continue;
    const std::string name = "uwb/v1/" + entry.path().filename().string();
    const google::protobuf::FileDescriptor* file = pool.FindFileByName(name);
    if (file == nullptr) {
      // Not linked into the server (uwb-sim's truth format): then it must define no service.
      std::ifstream text(entry.path());
      for (std::string line; std::getline(text, line);) {
        EXPECT_NE(line.rfind("service ", 0), 0u) << name << " has a service the server lacks";
      }
      continue;
    }
    for (int s = 0; s < file->service_count(); ++s) {
      const google::protobuf::ServiceDescriptor* service = file->service(s);
      for (int m = 0; m < service->method_count(); ++m) {
        api.insert(absl::StrCat("/", service->full_name(), "/", service->method(m)->name()));
      }
    }
  }
  ASSERT_GE(api.size(), 26u);
  // "Fleet.CreateDevice" -> "/uwb.v1.Fleet/CreateDevice"
  auto full = [](const std::string& name) {
    return absl::StrCat("/uwb.v1.", absl::StrReplaceAll(name, {{".", "/"}}));
  };
  std::set<std::string> tested;
  for (const Rpc& rpc : AllRpcs()) tested.insert(full(rpc.name));
  std::set<std::string> in_table;
  for (const edge::RpcRoles& row : edge::RoleTable()) in_table.insert(std::string(row.method));
  for (const std::string& method : api) {
    EXPECT_TRUE(in_table.count(method)) << method << " has no row in server/edge/roles.cc";
    EXPECT_TRUE(tested.count(method)) << method << " has no call in AllRpcs()";
  }
  for (const std::string& method : in_table) {
    EXPECT_TRUE(api.count(method)) << "the role table names " << method << ", not in the API";
  }
  // And the test's expectations are the table's.
  for (const Rpc& r : AllRpcs()) {
    const std::vector<edge::Role>* roles = edge::RolesFor(full(r.name));
    if (roles == nullptr) continue;  // reported above
    auto has = [&](edge::Role role) {
      return std::find(roles->begin(), roles->end(), role) != roles->end();
    };
    EXPECT_EQ(has(edge::Role::kGateway), r.gateway) << r.name;
    EXPECT_EQ(has(edge::Role::kOperator), r.op) << r.name;
    EXPECT_EQ(has(edge::Role::kViewer), r.viewer) << r.name;
  }
}

TEST(RolesTest, OperatorManagesDevicesEndToEnd) {
  test::TempDir dir("roles-fleet");
  auto server = test::StartServer(dir, test::WithTestTokens());
  const client::Connection op = test::ConnectionTo(*server, test::kOperatorToken);
  auto stub = v1::Fleet::NewStub(*client::MakeChannel(op));
  auto call = [&](auto method, const auto& request, auto* response) {
    grpc::ClientContext context;
    test::ReadyCall(op, context);
    return ((*stub).*method)(&context, request, response);
  };
  v1::CreateDeviceRequest create;
  create.mutable_device()->set_id("A7");
  create.mutable_device()->set_role(v1::DEVICE_ROLE_ANCHOR);
  create.mutable_device()->mutable_position()->set_x_m(3.5);
  create.mutable_device()->set_delay_ticks(32880);
  (*create.mutable_device()->mutable_metadata())["room"] = "lab-2";
  v1::Device created;
  ASSERT_TRUE(call(&v1::Fleet::Stub::CreateDevice, create, &created).ok());
  EXPECT_EQ(created.position().x_m(), 3.5);
  EXPECT_GT(created.created_ns(), 0);
  EXPECT_EQ(call(&v1::Fleet::Stub::CreateDevice, create, &created).error_code(),
            grpc::StatusCode::ALREADY_EXISTS);
  v1::GetDeviceRequest get;
  get.set_id("A7");
  v1::Device got;
  ASSERT_TRUE(call(&v1::Fleet::Stub::GetDevice, get, &got).ok());
  EXPECT_EQ(got.metadata().at("room"), "lab-2");
  EXPECT_EQ(got.delay_ticks(), 32880);
  v1::CreateDeviceRequest bad = create;
  bad.mutable_device()->set_role(v1::DEVICE_ROLE_UNSPECIFIED);
  bad.mutable_device()->set_id("A8");
  const grpc::Status s = call(&v1::Fleet::Stub::CreateDevice, bad, &created);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("device.role"), std::string::npos) << s.error_message();
  v1::DeleteDeviceRequest del;
  del.set_id("A7");
  v1::DeleteDeviceResponse deleted;
  EXPECT_TRUE(call(&v1::Fleet::Stub::DeleteDevice, del, &deleted).ok());
  EXPECT_EQ(call(&v1::Fleet::Stub::GetDevice, get, &got).error_code(), grpc::StatusCode::NOT_FOUND);
}

}  // namespace
}  // namespace uwb
