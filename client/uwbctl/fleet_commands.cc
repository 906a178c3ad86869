// uwbctl devices ..., gateways ..., health.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/cli_time.h"
#include "client/fleet_file.h"
#include "client/uwbctl/command.h"
#include "client/uwbctl/pages.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "server/core/status_macros.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb::uwbctl {
namespace {

using FleetStub = v1::Fleet::Stub;

absl::Status NeedWords(const Context& c, size_t n, const char* what) {
  if (c.words.size() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("expected ", what, "; got ", c.words.size(), " positional argument(s)"));
  }
  return absl::OkStatus();
}

// "anchor" or "tag"; the proto names (DEVICE_ROLE_ANCHOR) are accepted too.
absl::StatusOr<v1::DeviceRole> ParseRole(const std::string& text) {
  const auto* v = client::ParseCliEnum(*v1::DeviceRole_descriptor(), text);
  if (v == nullptr || v->number() == v1::DEVICE_ROLE_UNSPECIFIED) {
    return absl::InvalidArgumentError(
        absl::StrCat("--role: '", text, "' is not accepted; use anchor or tag"));
  }
  return static_cast<v1::DeviceRole>(v->number());
}

std::string RoleText(v1::DeviceRole role) {
  return client::CliEnumWord(*v1::DeviceRole_descriptor()->FindValueByNumber(role));
}

// X,Y or X,Y,Z metres; `components` says how many were given.
absl::Status ParsePosition(const std::string& text, v1::Point* point, int* components) {
  std::vector<std::string> parts = absl::StrSplit(text, ',');
  double v[3] = {0, 0, 0};
  bool ok = parts.size() == 2 || parts.size() == 3;
  for (size_t k = 0; ok && k < parts.size(); ++k) {
    ok = absl::SimpleAtod(parts[k], &v[k]) && std::isfinite(v[k]);
  }
  if (!ok) {
    return absl::InvalidArgumentError(
        absl::StrCat("--position: '", text, "' is not accepted; expected X,Y or X,Y,Z in metres"));
  }
  point->set_x_m(v[0]);
  point->set_y_m(v[1]);
  point->set_z_m(v[2]);
  *components = static_cast<int>(parts.size());
  return absl::OkStatus();
}

template <typename Request, typename Response>
absl::Status Call(const Context& c, FleetStub& stub,
                  grpc::Status (FleetStub::*method)(grpc::ClientContext*, const Request&,
                                                    Response*),
                  const Request& request, Response* response) {
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  return ServerError((stub.*method)(&context, request, response));
}

absl::StatusOr<std::vector<v1::Device>> ListDevices(const Context& c, FleetStub& stub) {
  v1::ListDevicesResponse response;
  if (auto s = ReadPages(
          v1::ListDevicesRequest(),
          [&](const v1::ListDevicesRequest& r, v1::ListDevicesResponse* page) {
            return Call(c, stub, &FleetStub::ListDevices, r, page);
          },
          [](v1::ListDevicesResponse& r) { return r.mutable_devices(); }, &response);
      !s.ok()) {
    return s;
  }
  std::vector<v1::Device> devices(response.devices().begin(), response.devices().end());
  std::sort(devices.begin(), devices.end(),
            [](const v1::Device& a, const v1::Device& b) { return NaturalLess(a.id(), b.id()); });
  return devices;
}

// A position given as X,Y on a site whose anchors are not all at z = 0 would silently put the
// device on the floor: refused, naming the anchors' heights.
absl::Status CheckTwoComponentPosition(const Context& c, FleetStub& stub, const std::string& id,
                                       const std::string& text) {
  UWB_ASSIGN_OR_RETURN(std::vector<v1::Device> devices, ListDevices(c, stub));
  double lo = 0, hi = 0;
  bool any = false;
  for (const v1::Device& d : devices) {
    if (d.id() == id || d.role() != v1::DEVICE_ROLE_ANCHOR || !d.has_position()) continue;
    lo = any ? std::min(lo, d.position().z_m()) : d.position().z_m();
    hi = any ? std::max(hi, d.position().z_m()) : d.position().z_m();
    any = true;
  }
  if (any && (lo != 0 || hi != 0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--position: '%s' has no z, but the site is 3D (anchors at z %.2f to %.2f m); give "
        "X,Y,Z in metres",
        text, lo, hi));
  }
  return absl::OkStatus();
}

void WarnAnchorWithoutPosition(const v1::Device& d) {
  if (d.role() == v1::DEVICE_ROLE_ANCHOR && !d.has_position()) {
    std::cerr << "warning: anchor " << d.id()
              << " has no position: positioning and --reference surveyed skip it until it has "
                 "one (uwbctl devices update "
              << d.id() << " --position X,Y,Z)\n";
  }
}

void PrintDevice(const v1::Device& d) {
  const std::string position = d.has_position()
                                   ? absl::StrFormat("%.3f,%.3f,%.3f", d.position().x_m(),
                                                     d.position().y_m(), d.position().z_m())
                                   : "-";
  const std::string delay = d.has_delay_ticks() ? absl::StrFormat("%.2f", d.delay_ticks()) : "-";
  std::cout << absl::StrFormat("%-16s %-7s %-26s %s\n", d.id(), RoleText(d.role()), position,
                               delay);
}

void PrintDeviceHeader() {
  std::cout << absl::StrFormat("%-16s %-7s %-26s %s\n", "ID", "ROLE", "POSITION (m)",
                               "DELAY (ticks)");
}

// The flags of devices add / update onto `d`; what is not given stays as it is.
absl::Status ApplyDeviceFlags(const Context& c, FleetStub& stub, v1::Device* d) {
  if (c.flags->Given("role")) {
    UWB_ASSIGN_OR_RETURN(v1::DeviceRole role, ParseRole(c.flags->String("role")));
    d->set_role(role);
  }
  if (c.flags->Given("position")) {
    int components = 0;
    const std::string text = c.flags->String("position");
    if (auto s = ParsePosition(text, d->mutable_position(), &components); !s.ok()) return s;
    if (components == 2) {
      if (auto s = CheckTwoComponentPosition(c, stub, d->id(), text); !s.ok()) return s;
    }
  }
  if (c.flags->Given("delay-ticks")) {
    UWB_ASSIGN_OR_RETURN(double delay, c.flags->Double("delay-ticks", 0, 131070));
    d->set_delay_ticks(delay);
  }
  return absl::OkStatus();
}

absl::Status PrintOne(const Context& c, const v1::Device& d) {
  if (c.json) {
    PrintJson(d);
  } else {
    PrintDeviceHeader();
    PrintDevice(d);
  }
  WarnAnchorWithoutPosition(d);
  return absl::OkStatus();
}

absl::Status DevicesAdd(const Context& c) {
  if (auto s = NeedWords(c, 1, "one device ID"); !s.ok()) return s;
  if (!c.flags->Given("role")) {
    return absl::InvalidArgumentError("--role is required: anchor or tag");
  }
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  v1::CreateDeviceRequest request;
  request.mutable_device()->set_id(c.words[0]);
  if (auto s = ApplyDeviceFlags(c, **stub, request.mutable_device()); !s.ok()) return s;
  v1::Device created;
  absl::Status s = Call(c, **stub, &FleetStub::CreateDevice, request, &created);
  if (s.code() == absl::StatusCode::kAlreadyExists) {
    return ServerError(absl::AlreadyExistsError(
        absl::StrCat("device '", c.words[0], "' already exists; change it with `uwbctl devices ",
                     "update ", c.words[0], " [--role R] [--position X,Y,Z] [--delay-ticks T]`")));
  }
  if (!s.ok()) return s;
  return PrintOne(c, created);
}

// Changes only what the flags give; the rest of the stored device is kept.
absl::Status DevicesUpdate(const Context& c) {
  if (auto s = NeedWords(c, 1, "one device ID"); !s.ok()) return s;
  if (!c.flags->Given("role") && !c.flags->Given("position") && !c.flags->Given("delay-ticks")) {
    return absl::InvalidArgumentError(
        "nothing to change: give --role, --position and/or --delay-ticks");
  }
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  v1::GetDeviceRequest get;
  get.set_id(c.words[0]);
  v1::UpdateDeviceRequest update;
  if (auto s = Call(c, **stub, &FleetStub::GetDevice, get, update.mutable_device()); !s.ok()) {
    return s;
  }
  if (auto s = ApplyDeviceFlags(c, **stub, update.mutable_device()); !s.ok()) return s;
  v1::Device updated;
  if (auto s = Call(c, **stub, &FleetStub::UpdateDevice, update, &updated); !s.ok()) return s;
  return PrintOne(c, updated);
}

// Registers every device of a fleet CSV: created when new; when it exists, only the fields the
// file states change (an empty delay_ticks or position keeps the stored one).
absl::Status DevicesImport(const Context& c) {
  if (auto s = NeedWords(c, 1, "one FLEET.csv (id,role,x_m,y_m,z_m[,delay_ticks])"); !s.ok()) {
    return s;
  }
  UWB_ASSIGN_OR_RETURN(std::vector<FleetEntry> entries, ReadFleetFile(c.words[0]));
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  int created = 0, updated = 0;
  for (const FleetEntry& e : entries) {
    v1::Device d;
    d.set_id(e.id);
    d.set_role(e.role == "anchor" ? v1::DEVICE_ROLE_ANCHOR : v1::DEVICE_ROLE_TAG);
    if (e.position_m) {
      d.mutable_position()->set_x_m((*e.position_m)[0]);
      d.mutable_position()->set_y_m((*e.position_m)[1]);
      d.mutable_position()->set_z_m((*e.position_m)[2]);
    }
    if (e.delay_ticks) d.set_delay_ticks(*e.delay_ticks);
    v1::Device stored;
    v1::CreateDeviceRequest create;
    *create.mutable_device() = d;
    absl::Status s = Call(c, **stub, &FleetStub::CreateDevice, create, &stored);
    if (s.code() == absl::StatusCode::kAlreadyExists) {
      v1::GetDeviceRequest get;
      get.set_id(e.id);
      v1::UpdateDeviceRequest update;
      s = Call(c, **stub, &FleetStub::GetDevice, get, update.mutable_device());
      if (s.ok()) {
        v1::Device& merged = *update.mutable_device();
        merged.set_role(d.role());
        if (d.has_position()) *merged.mutable_position() = d.position();
        if (d.has_delay_ticks()) merged.set_delay_ticks(d.delay_ticks());
        s = Call(c, **stub, &FleetStub::UpdateDevice, update, &stored);
      }
      ++updated;
    } else {
      ++created;
    }
    if (!s.ok()) {
      return ServerError(
          absl::Status(s.code(), absl::StrCat("device '", e.id, "': ", s.message())));
    }
    WarnAnchorWithoutPosition(stored);
  }
  if (c.json) {
    std::cout << absl::StrFormat("{\"file\":%s,\"created\":%d,\"updated\":%d}\n",
                                 JsonQuote(c.words[0]), created, updated);
  } else {
    std::cout << c.words[0] << ": " << created << " devices created, " << updated << " updated\n";
  }
  return absl::OkStatus();
}

absl::Status DevicesList(const Context& c) {
  std::optional<v1::DeviceRole> role;
  if (c.flags->Given("role")) {
    UWB_ASSIGN_OR_RETURN(v1::DeviceRole r, ParseRole(c.flags->String("role")));
    role = r;
  }
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  UWB_ASSIGN_OR_RETURN(std::vector<v1::Device> devices, ListDevices(c, **stub));
  v1::ListDevicesResponse response;
  for (const v1::Device& d : devices) {
    if (!role || d.role() == *role) *response.add_devices() = d;
  }
  if (c.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  PrintDeviceHeader();
  for (const v1::Device& d : response.devices()) PrintDevice(d);
  return absl::OkStatus();
}

absl::Status DevicesRemove(const Context& c) {
  if (auto s = NeedWords(c, 1, "one device ID"); !s.ok()) return s;
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  v1::DeleteDeviceRequest request;
  request.set_id(c.words[0]);
  v1::DeleteDeviceResponse response;
  if (auto s = Call(c, **stub, &FleetStub::DeleteDevice, request, &response); !s.ok()) return s;
  if (c.json) {
    std::cout << "{\"deleted\":" << JsonQuote(c.words[0]) << "}\n";
  } else {
    std::cout << "deleted " << c.words[0] << "\n";
  }
  return absl::OkStatus();
}

absl::Status GatewaysList(const Context& c) {
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  v1::ListGatewaysResponse response;
  if (auto s = ReadPages(
          v1::ListGatewaysRequest(),
          [&](const v1::ListGatewaysRequest& r, v1::ListGatewaysResponse* page) {
            return Call(c, **stub, &FleetStub::ListGateways, r, page);
          },
          [](v1::ListGatewaysResponse& r) { return r.mutable_gateways(); }, &response);
      !s.ok()) {
    return s;
  }
  std::sort(response.mutable_gateways()->begin(), response.mutable_gateways()->end(),
            [](const v1::Gateway& a, const v1::Gateway& b) { return NaturalLess(a.id(), b.id()); });
  if (c.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat("%-20s %-24s %s\n", "ID", "LAST SEEN (UTC)", "DESCRIPTION");
  for (const v1::Gateway& g : response.gateways()) {
    std::cout << absl::StrFormat("%-20s %-24s %s\n", g.id(), client::FormatTimeNs(g.last_seen_ns()),
                                 g.description());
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
  if (auto s = (*stub)->Check(&context, request, &response); !s.ok()) return ServerError(s);
  const std::string status = client::CliEnumWord(
      *grpc::health::v1::HealthCheckResponse::ServingStatus_descriptor()->FindValueByNumber(
          response.status()));
  if (c.json) {
    PrintJson(response);
  } else {
    std::cout << c.connection.server << ": " << status << "\n";
  }
  return response.status() == grpc::health::v1::HealthCheckResponse::SERVING
             ? absl::OkStatus()
             : ServerError(absl::UnavailableError(absl::StrCat("the server reports ", status)));
}

const std::vector<FlagSpec> kDeviceFlags = {
    {"role", "", "anchor or tag"},
    {"position", "", "X,Y,Z in metres, site frame (X,Y only on a 2D site: anchors at z 0)"},
    {"delay-ticks", "", "total antenna delay currently programmed, ticks (0-131070)"}};

}  // namespace

std::vector<Command> FleetCommands() {
  return {
      {"devices add", "ID --role anchor|tag [--position X,Y,Z] [--delay-ticks T]",
       "register a device (anchors with their surveyed position, metres)", kDeviceFlags,
       DevicesAdd},
      {"devices update", "ID [--role anchor|tag] [--position X,Y,Z] [--delay-ticks T]",
       "change a registered device; what is not given is kept", kDeviceFlags, DevicesUpdate},
      {"devices import",
       "FLEET.csv",
       "register or update every device of a fleet CSV (id,role,x_m,y_m,z_m,delay_ticks); "
       "empty fields keep what is stored",
       {},
       DevicesImport},
      {"devices list",
       "[--role anchor|tag]",
       "list registered devices (natural order: A2 before A10)",
       {{"role", "", "only this role"}},
       DevicesList},
      {"devices rm", "ID", "delete a device (its samples are kept)", {}, DevicesRemove},
      {"gateways list", "", "list gateways and when they last sent", {}, GatewaysList},
      {"health", "", "check that the server is serving", {}, Health},
  };
}

}  // namespace uwb::uwbctl
