// uwbctl zones add|list|rm|events: geofencing zones and their enter/exit events.
#include <cstdint>
#include <iostream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/cli_time.h"
#include "client/uwbctl/command.h"
#include "client/uwbctl/pages.h"
#include "server/core/status_macros.h"
#include "server/wire/status.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb::uwbctl {
namespace {

constexpr char kEventHeader[] = "%-8s %20s %-5s %-16s %-16s %9s %9s %9s %20s\n";
constexpr char kEventRow[] = "%-8d %20d %-5s %-16s %-16s %9.3f %9.3f %9.3f %20d\n";

absl::Status NeedName(const Context& c) {
  if (c.words.size() != 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("expected one zone NAME; got ", c.words.size(), " positional argument(s)"));
  }
  return absl::OkStatus();
}

// "x,y;x,y;..." in metres.
absl::Status ParsePolygon(const std::string& text, v1::Zone* zone) {
  if (text.empty()) {
    return absl::InvalidArgumentError(
        "--polygon is required: X,Y;X,Y;X,Y;... in metres (at least 3 vertices)");
  }
  int k = 0;
  for (absl::string_view vertex : absl::StrSplit(text, ';')) {
    std::vector<std::string> xy = absl::StrSplit(vertex, ',');
    double x = 0, y = 0;
    if (xy.size() != 2 || !absl::SimpleAtod(xy[0], &x) || !absl::SimpleAtod(xy[1], &y)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--polygon: vertex ", k, " '", std::string(vertex),
                       "' is not accepted; expected X,Y in metres, vertices separated by ';'"));
    }
    v1::Vertex* v = zone->add_polygon();
    v->set_x_m(x);
    v->set_y_m(y);
    ++k;
  }
  return absl::OkStatus();
}

std::string PolygonText(const v1::Zone& z) {
  return absl::StrJoin(z.polygon(), ";", [](std::string* out, const v1::Vertex& v) {
    absl::StrAppend(out, absl::StrFormat("%g,%g", v.x_m(), v.y_m()));
  });
}

void PrintZone(const v1::Zone& z) {
  const std::string band =
      z.has_z_min_m() ? absl::StrFormat("%g..%g", z.z_min_m(), z.z_max_m()) : std::string("-");
  const std::string occupants =
      z.occupant_tag_ids().empty() ? std::string("-") : absl::StrJoin(z.occupant_tag_ids(), ",");
  std::cout << absl::StrFormat("%-16s %-12s %-20s %s\n", z.id(), band, occupants, PolygonText(z));
}

absl::Status ZonesAdd(const Context& c) {
  if (auto s = NeedName(c); !s.ok()) return s;
  v1::CreateZoneRequest request;
  v1::Zone* zone = request.mutable_zone();
  zone->set_id(c.words[0]);
  if (auto s = ParsePolygon(c.flags->String("polygon"), zone); !s.ok()) return s;
  if (c.flags->Given("z-min")) {
    UWB_ASSIGN_OR_RETURN(double z, c.flags->Double("z-min", -1e6, 1e6));
    zone->set_z_min_m(z);
  }
  if (c.flags->Given("z-max")) {
    UWB_ASSIGN_OR_RETURN(double z, c.flags->Double("z-max", -1e6, 1e6));
    zone->set_z_max_m(z);
  }
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  v1::Zone created;
  if (auto s = (*stub)->CreateZone(&context, request, &created); !s.ok()) {
    return wire::FromGrpcStatus(s);
  }
  if (c.json) {
    PrintJson(created);
  } else {
    PrintZone(created);
  }
  return absl::OkStatus();
}

absl::Status ZonesList(const Context& c) {
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  // Page after page: the server answers at most one page a call.
  v1::ListZonesResponse response;
  v1::ListZonesRequest request;
  do {
    grpc::ClientContext context;
    client::AttachToken(c.connection, context);
    v1::ListZonesResponse page;
    if (auto s = (*stub)->ListZones(&context, request, &page); !s.ok()) {
      return wire::FromGrpcStatus(s);
    }
    for (v1::Zone& z : *page.mutable_zones()) *response.add_zones() = std::move(z);
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());
  if (c.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat("%-16s %-12s %-20s %s\n", "ZONE", "Z BAND (m)", "OCCUPANTS",
                               "POLYGON (x,y m)");
  for (const v1::Zone& z : response.zones()) PrintZone(z);
  return absl::OkStatus();
}

absl::Status ZonesRemove(const Context& c) {
  if (auto s = NeedName(c); !s.ok()) return s;
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  v1::DeleteZoneRequest request;
  request.set_id(c.words[0]);
  v1::DeleteZoneResponse response;
  if (auto s = (*stub)->DeleteZone(&context, request, &response); !s.ok()) {
    return wire::FromGrpcStatus(s);
  }
  if (c.json) {
    std::cout << "{\"deleted\": " << JsonQuote(c.words[0]) << "}\n";
  } else {
    std::cout << "deleted zone " << c.words[0] << "\n";
  }
  return absl::OkStatus();
}

void PrintEvent(const Context& c, const v1::ZoneEvent& e) {
  if (c.json) {
    PrintJson(e);
    return;
  }
  std::cout << absl::StrFormat(kEventRow, e.id(), e.time_ns(),
                               e.kind() == v1::ZONE_EVENT_KIND_ENTER ? "enter" : "exit",
                               e.zone_id(), e.tag_id(), e.position().x_m(), e.position().y_m(),
                               e.position().z_m(), e.confirmed_ns());
}

void PrintEventHeader() {
  std::cout << absl::StrFormat(kEventHeader, "ID", "TIME (Unix ns)", "KIND", "ZONE", "TAG", "X (m)",
                               "Y (m)", "Z (m)", "CONFIRMED (Unix ns)");
}

absl::Status WatchEvents(const Context& c, v1::Fleet::Stub& stub, int64_t count) {
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  v1::WatchZoneEventsRequest request;
  if (!c.flags->String("zone").empty()) request.add_zone_ids(c.flags->String("zone"));
  if (!c.flags->String("tag").empty()) request.add_tag_ids(c.flags->String("tag"));
  auto reader = stub.WatchZoneEvents(&context, request);
  if (!c.json) PrintEventHeader();
  std::cout.flush();
  int64_t seen = 0;
  for (v1::ZoneEvent e; reader->Read(&e);) {
    PrintEvent(c, e);
    std::cout.flush();
    if (count > 0 && ++seen >= count) {
      context.TryCancel();
      break;
    }
  }
  const grpc::Status s = reader->Finish();
  if (count > 0 && seen >= count) return absl::OkStatus();
  return wire::FromGrpcStatus(s);
}

absl::Status ZonesEvents(const Context& c) {
  absl::StatusOr<int64_t> from = WindowStart(c);
  absl::StatusOr<int64_t> to = client::ParseTimeNs("--to", c.flags->String("to"));
  absl::StatusOr<int64_t> limit = c.flags->Int("limit", 0, INT64_MAX);
  absl::StatusOr<int64_t> count = c.flags->Int("count", 0, INT64_MAX);
  for (const absl::Status& s : {from.status(), to.status(), limit.status(), count.status()}) {
    if (!s.ok()) return s;
  }
  auto stub = MakeStub<v1::Fleet>(c);
  if (!stub.ok()) return stub.status();
  if (c.flags->Bool("watch")) return WatchEvents(c, **stub, *count);
  v1::ListZoneEventsRequest request;
  request.set_zone_id(c.flags->String("zone"));
  request.set_tag_id(c.flags->String("tag"));
  request.set_from_ns(*from);
  request.set_to_ns(*to);
  request.set_limit(*limit);
  v1::ListZoneEventsResponse response;
  if (auto s = ReadPages(
          request,
          [&](const v1::ListZoneEventsRequest& r, v1::ListZoneEventsResponse* page) {
            grpc::ClientContext context;
            client::AttachToken(c.connection, context);
            return wire::FromGrpcStatus((*stub)->ListZoneEvents(&context, r, page));
          },
          [](v1::ListZoneEventsResponse& r) { return r.mutable_events(); }, &response, *limit);
      !s.ok()) {
    return s;
  }
  if (c.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  PrintEventHeader();
  for (const v1::ZoneEvent& e : response.events()) PrintEvent(c, e);
  return absl::OkStatus();
}

}  // namespace

std::vector<Command> ZoneCommands() {
  return {
      {"zones add",
       "NAME --polygon X,Y;X,Y;X,Y;... [--z-min M --z-max M]",
       "define a zone: a simple polygon in the site frame (metres), optionally a height band",
       {{"polygon", "", "vertices in boundary order, X,Y in metres, separated by ';'"},
        {"z-min", "", "lowest height counted inside, metres (with --z-max)"},
        {"z-max", "", "highest height counted inside, metres (with --z-min)"}},
       ZonesAdd},
      {"zones list", "", "list zones with the tags inside them now", {}, ZonesList},
      {"zones rm", "NAME", "delete a zone (its events are kept)", {}, ZonesRemove},
      {"zones events",
       "[--zone Z] [--tag T] [--from T | --since 10m] [--to T] [--limit N] [--watch [--count N]]",
       "stored enter/exit events (oldest first), or with --watch new ones as they happen",
       {{"zone", "", "only this zone"},
        {"tag", "", "only this tag"},
        {"from", "0", "events from this time: Unix ns or RFC 3339 (2026-12-13T08:00Z), inclusive"},
        {"since", "", "the last duration (10m, 2h): --from now minus it"},
        {"to", "0", "events before this time (0: no limit)"},
        {"limit", "0", "at most N events (0: all)"},
        {"watch", "", "stream new events until interrupted", true},
        {"count", "0", "with --watch: stop after N events (0: never)"}},
       ZonesEvents},
  };
}

}  // namespace uwb::uwbctl
