// uwbctl devices ..., gateways ..., health.
#include <cstdio>
#include <iostream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/fleet_file.h"
#include "client/uwbctl/command.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "server/rpc/status.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb::uwbctl {
namespace {

absl::Status NeedWords(const Context& c, size_t n, const char* what) {
  if (c.words.size() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("expected ", what, "; got ", c.words.size(), " positional argument(s)"));
  }
  return absl::OkStatus();
}

absl::StatusOr<v1::DeviceRole> ParseRole(const std::string& text) {
  if (text == "anchor") return v1::DEVICE_ROLE_ANCHOR;
  if (text == "tag") return v1::DEVICE_ROLE_TAG;
  return absl::InvalidArgumentError(
      absl::StrCat("--role: '", text, "' is not accepted; use anchor or tag"));
}

absl::Status ParsePosition(const std::string& text, v1::Point* point) {
  std::vector<std::string> parts = absl::StrSplit(text, ',');
  double v[3] = {0, 0, 0};
  bool ok = parts.size() == 2 || parts.size() == 3;
  for (size_t k = 0; ok && k < parts.size(); ++k) ok = absl::SimpleAtod(parts[k], &v[k]);
  if (!ok) {
    return absl::InvalidArgumentError(
        absl::StrCat("--position: '", text, "' is not accepted; expected X,Y or X,Y,Z in metres"));
  }
  point->set_x_m(v[0]);
  point->set_y_m(v[1]);
  point->set_z_m(v[2]);
  return absl::OkStatus();
}

std::string RoleText(v1::DeviceRole role) {
  return role == v1::DEVICE_ROLE_ANCHOR ? "anchor" : role == v1::DEVICE_ROLE_TAG ? "tag" : "?";
}

void PrintDevice(const v1::Device& d) {
  const std::string position = d.has_position()
                                   ? absl::StrFormat("%.3f,%.3f,%.3f", d.position().x_m(),
                                                     d.position().y_m(), d.position().z_m())
                                   : "-";
  const std::string delay =
      d.has_antenna_delay_ticks() ? absl::StrFormat("%.2f", d.antenna_delay_ticks()) : "-";
  std::cout << absl::StrFormat("%-16s %-7s %-26s %s\n", d.id(), RoleText(d.role()), position,
                               delay);
}

absl::Status DevicesAdd(const Context& c) {
  if (auto s = NeedWords(c, 1, "one device ID"); !s.ok()) return s;
  v1::CreateDeviceRequest request;
  v1::Device* d = request.mutable_device();
  d->set_id(c.words[0]);
  absl::StatusOr<v1::DeviceRole> role = ParseRole(c.flags->String("role"));
  if (!role.ok()) return role.status();
  d->set_role(*role);
  if (c.flags->Given("position")) {
    if (auto s = ParsePosition(c.flags->String("position"), d->mutable_position()); !s.ok()) {
      return s;
    }
  }
  if (c.flags->Given("delay-ticks")) {
    absl::StatusOr<double> delay = c.flags->Double("delay-ticks", 0, 131070);
    if (!delay.ok()) return delay.status();
    d->set_antenna_delay_ticks(*delay);
  }
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  v1::Device created;
  if (auto s = (*stub)->CreateDevice(&context, request, &created); !s.ok()) {
    return rpc::FromGrpcStatus(s);
  }
  if (c.json) {
    PrintJson(created);
  } else {
    PrintDevice(created);
  }
  return absl::OkStatus();
}

// Registers every device of a fleet CSV: created when new, updated when it exists.
absl::Status DevicesImport(const Context& c) {
  if (auto s = NeedWords(c, 1, "one FLEET.csv (id,role,x_m,y_m,z_m)"); !s.ok()) return s;
  absl::StatusOr<std::vector<FleetEntry>> entries = ReadFleetFile(c.words[0]);
  if (!entries.ok()) return entries.status();
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  int created = 0, updated = 0;
  for (const FleetEntry& e : *entries) {
    v1::Device d;
    d.set_id(e.id);
    d.set_role(e.role == "anchor" ? v1::DEVICE_ROLE_ANCHOR : v1::DEVICE_ROLE_TAG);
    if (e.position_m) {
      d.mutable_position()->set_x_m((*e.position_m)[0]);
      d.mutable_position()->set_y_m((*e.position_m)[1]);
      d.mutable_position()->set_z_m((*e.position_m)[2]);
    }
    v1::Device stored;
    grpc::ClientContext create_context;
    client::AttachToken(c.connection, create_context);
    v1::CreateDeviceRequest create;
    *create.mutable_device() = d;
    grpc::Status s = (*stub)->CreateDevice(&create_context, create, &stored);
    if (s.error_code() == grpc::StatusCode::ALREADY_EXISTS) {
      grpc::ClientContext update_context;
      client::AttachToken(c.connection, update_context);
      v1::UpdateDeviceRequest update;
      *update.mutable_device() = d;
      s = (*stub)->UpdateDevice(&update_context, update, &stored);
      ++updated;
    } else {
      ++created;
    }
    if (!s.ok()) {
      return absl::Status(rpc::FromGrpcStatus(s).code(),
                          absl::StrCat("device '", e.id, "': ", s.error_message()));
    }
  }
  if (c.json) {
    std::cout << absl::StrFormat("{\"file\": %s, \"created\": %d, \"updated\": %d}\n",
                                 JsonQuote(c.words[0]), created, updated);
  } else {
    std::cout << c.words[0] << ": " << created << " devices created, " << updated << " updated\n";
  }
  return absl::OkStatus();
}

absl::Status DevicesList(const Context& c) {
  v1::ListDevicesRequest request;
  if (c.flags->Given("role")) {
    absl::StatusOr<v1::DeviceRole> role = ParseRole(c.flags->String("role"));
    if (!role.ok()) return role.status();
    request.set_role(*role);
  }
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  v1::ListDevicesResponse response;
  if (auto s = (*stub)->ListDevices(&context, request, &response); !s.ok()) {
    return rpc::FromGrpcStatus(s);
  }
  if (c.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat("%-16s %-7s %-26s %s\n", "ID", "ROLE", "POSITION (m)",
                               "DELAY (ticks)");
  for (const v1::Device& d : response.devices()) PrintDevice(d);
  return absl::OkStatus();
}

absl::Status DevicesRemove(const Context& c) {
  if (auto s = NeedWords(c, 1, "one device ID"); !s.ok()) return s;
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  v1::DeleteDeviceRequest request;
  request.set_id(c.words[0]);
  v1::DeleteDeviceResponse response;
  if (auto s = (*stub)->DeleteDevice(&context, request, &response); !s.ok()) {
    return rpc::FromGrpcStatus(s);
  }
  if (c.json) {
    std::cout << "{\"deleted\": " << JsonQuote(c.words[0]) << "}\n";
  } else {
    std::cout << "deleted " << c.words[0] << "\n";
  }
  return absl::OkStatus();
}

absl::Status GatewaysList(const Context& c) {
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  v1::ListGatewaysResponse response;
  if (auto s = (*stub)->ListGateways(&context, {}, &response); !s.ok()) {
    return rpc::FromGrpcStatus(s);
  }
  if (c.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat("%-20s %-22s %s\n", "ID", "LAST SEEN (Unix ns)", "DESCRIPTION");
  for (const v1::Gateway& g : response.gateways()) {
    std::cout << absl::StrFormat("%-20s %-22d %s\n", g.id(), g.last_seen_ns(), g.description());
  }
  return absl::OkStatus();
}

absl::Status Health(const Context& c) {
  auto stub = MakeStub<grpc::health::v1::Health>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  if (auto s = (*stub)->Check(&context, request, &response); !s.ok()) {
    return rpc::FromGrpcStatus(s);
  }
  const std::string status =
      grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
  if (c.json) {
    PrintJson(response);
  } else {
    std::cout << c.connection.server << ": " << status << "\n";
  }
  return response.status() == grpc::health::v1::HealthCheckResponse::SERVING
             ? absl::OkStatus()
             : absl::UnavailableError(absl::StrCat("the server reports ", status));
}

}  // namespace

std::vector<Command> FleetCommands() {
  return {
      {"devices add",
       "ID --role anchor|tag [--position X,Y[,Z]] [--delay-ticks T]",
       "register a device (anchors with their surveyed position, metres)",
       {{"role", "", "anchor or tag (required)"},
        {"position", "", "X,Y or X,Y,Z in metres, site frame"},
        {"delay-ticks", "", "total antenna delay currently programmed, ticks"}},
       DevicesAdd},
      {"devices import",
       "FLEET.csv",
       "register or update every device of a fleet CSV (id,role,x_m,y_m,z_m)",
       {},
       DevicesImport},
      {"devices list",
       "[--role anchor|tag]",
       "list registered devices",
       {{"role", "", "only this role"}},
       DevicesList},
      {"devices rm", "ID", "delete a device (its samples are kept)", {}, DevicesRemove},
      {"gateways list", "", "list gateways and when they last sent", {}, GatewaysList},
      {"health", "", "check that the server is serving", {}, Health},
  };
}

}  // namespace uwb::uwbctl
