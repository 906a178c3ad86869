// Issue 25, item 3: read routes whose answers grew with the data. A track of 501 k fixes was
// one 95 MB answer (5.5 GB peak in the server over HTTP; uwbctl refused it, over its 64 MB
// message limit); every zone with every vertex was one 28.5 MB answer. Now each call answers at
// most one page with a token for the next, and uwbctl follows the pages. A real in-process
// server on loopback, its real SQLite file, and the real uwbctl binary.
#include "server/rpc/paging.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli_json.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/fleet.grpc.pb.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

using test::kOperatorToken;
using test::kViewerToken;

PositionFix FixAt(const std::string& tag, int64_t time_ns) {
  PositionFix f;
  f.tag = tag;
  f.time_ns = time_ns;
  f.x_m = 1;
  f.y_m = 2;
  f.z_m = 0.5;
  f.anchors_used = 4;
  f.quality = "good";
  return f;
}

void Append(UwbServer& server, const std::string& tag, int n) {
  std::vector<PositionFix> fixes;
  for (int k = 0; k < n; ++k) fixes.push_back(FixAt(tag, 1'000'000 + k * 1000));
  ASSERT_TRUE(server.store().positions().Append(fixes).ok());
}

// What `command` (a shell line) writes to stdout, once it has exited.
std::string Output(const std::string& command) {
  std::string out;
  if (FILE* pipe = popen(command.c_str(), "r")) {
    char buffer[65536];
    for (size_t n; (n = fread(buffer, 1, sizeof buffer, pipe)) > 0;) out.append(buffer, n);
    pclose(pipe);
  }
  return out;
}

grpc::Status GetTrack(UwbServer& server, const v1::GetTrackRequest& request,
                      v1::GetTrackResponse* response) {
  auto stub = v1::Positioning::NewStub(test::PlainChannel(server.port()));
  grpc::ClientContext context;
  context.AddMetadata("authorization", absl::StrCat("Bearer ", kViewerToken));
  context.set_deadline(std::chrono::system_clock::now() + test::kCallDeadline);
  context.set_wait_for_ready(true);
  return stub->GetTrack(&context, request, response);
}

TEST(PagingTest, ATrackIsReadPageByPageEachFixOnce) {
  test::TempDir dir("paging-track");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  Append(*server, "T0", 25);
  v1::GetTrackRequest request;
  request.set_tag_id("T0");
  request.set_limit(10);
  std::vector<int64_t> times;
  int pages = 0;
  do {
    v1::GetTrackResponse page;
    ASSERT_TRUE(GetTrack(*server, request, &page).ok());
    ASSERT_LE(page.positions_size(), 10);
    for (const v1::TagPosition& p : page.positions()) times.push_back(p.time_ns());
    request.set_page_token(page.next_page_token());
    ASSERT_LT(++pages, 10);
  } while (!request.page_token().empty());
  EXPECT_EQ(pages, 3);
  ASSERT_EQ(times.size(), 25u);
  for (size_t k = 0; k < times.size(); ++k) EXPECT_EQ(times[k], 1'000'000 + int64_t(k) * 1000);

  // A token that is not the server's, or a negative limit: INVALID_ARGUMENT naming it.
  v1::GetTrackResponse ignored;
  request.set_page_token("t1.12.x");
  grpc::Status bad = GetTrack(*server, request, &ignored);
  EXPECT_EQ(bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(bad.error_message().find("page_token 't1.12.x'"), std::string::npos)
      << bad.error_message();
  request.set_page_token("");
  request.set_limit(-1);
  bad = GetTrack(*server, request, &ignored);
  EXPECT_EQ(bad.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(bad.error_message().find("limit = -1"), std::string::npos) << bad.error_message();
}

// No answer holds more than its maximum, whatever the limit asked; uwbctl pages on.
TEST(PagingTest, NoTrackAnswerExceedsItsMaximumAndUwbctlReadsEveryPage) {
  test::TempDir dir("paging-max");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  const int total = static_cast<int>(rpc::kMaxTrackPage) * 2 + 5;
  Append(*server, "T0", total);
  for (const int64_t limit : {int64_t{0}, rpc::kMaxTrackPage + 1, int64_t{1} << 40}) {
    v1::GetTrackRequest request;
    request.set_tag_id("T0");
    request.set_limit(limit);
    v1::GetTrackResponse page;
    ASSERT_TRUE(GetTrack(*server, request, &page).ok());
    EXPECT_EQ(page.positions_size(), rpc::kMaxTrackPage) << "limit " << limit;
    EXPECT_FALSE(page.next_page_token().empty());
  }
  const auto uwbctl = [&](const std::string& args) {
    const std::string command =
        absl::StrCat(UWBCTL_BINARY, " --server 127.0.0.1:", server->port(), " --token ",
                     kViewerToken, " --json positions track T0 ", args, " 2>&1");
    const std::string out = Output(command);
    v1::GetTrackResponse all;
    const absl::Status parsed = client::FromCliJson(out, &all);
    EXPECT_TRUE(parsed.ok()) << parsed << ": " << out.substr(0, 500);
    return all;
  };
  const v1::GetTrackResponse all = uwbctl("");
  ASSERT_EQ(all.positions_size(), total);
  EXPECT_EQ(all.positions(total - 1).time_ns(), 1'000'000 + int64_t(total - 1) * 1000);
  EXPECT_TRUE(all.next_page_token().empty());
  EXPECT_EQ(uwbctl("--limit 10007").positions_size(), 10007) << "--limit across two pages";
}

TEST(PagingTest, ZonesComeAHundredAtATimeAndUwbctlListsThemAll) {
  test::TempDir dir("paging-zones");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  auto fleet = v1::Fleet::NewStub(test::PlainChannel(server->port()));
  const int total = static_cast<int>(rpc::kMaxZonePage) + 30;
  for (int k = 0; k < total; ++k) {
    v1::CreateZoneRequest create;
    v1::Zone* zone = create.mutable_zone();
    zone->set_id(absl::StrFormat("zone-%03d", k));
    for (const auto& [x, y] : std::vector<std::pair<double, double>>{{0, 0}, {1, 0}, {1, 1}}) {
      v1::Vertex* p = zone->add_polygon();
      p->set_x_m(x + k);
      p->set_y_m(y);
    }
    grpc::ClientContext context;
    context.AddMetadata("authorization", absl::StrCat("Bearer ", kOperatorToken));
    v1::Zone created;
    ASSERT_TRUE(fleet->CreateZone(&context, create, &created).ok());
  }
  v1::ListZonesRequest request;
  request.set_limit(1000);  // coerced to the maximum
  std::vector<std::string> ids;
  int pages = 0;
  do {
    grpc::ClientContext context;
    context.AddMetadata("authorization", absl::StrCat("Bearer ", kViewerToken));
    v1::ListZonesResponse page;
    ASSERT_TRUE(fleet->ListZones(&context, request, &page).ok());
    ASSERT_LE(page.zones_size(), rpc::kMaxZonePage);
    for (const v1::Zone& z : page.zones()) ids.push_back(z.id());
    request.set_page_token(page.next_page_token());
    ASSERT_LT(++pages, 10);
  } while (!request.page_token().empty());
  EXPECT_EQ(pages, 2);
  ASSERT_EQ(static_cast<int>(ids.size()), total);
  for (int k = 0; k < total; ++k) EXPECT_EQ(ids[k], absl::StrFormat("zone-%03d", k));

  const std::string command = absl::StrCat(UWBCTL_BINARY, " --server 127.0.0.1:", server->port(),
                                           " --token ", kViewerToken, " --json zones list 2>&1");
  const std::string out = Output(command);
  v1::ListZonesResponse listed;
  ASSERT_TRUE(client::FromCliJson(out, &listed).ok()) << out.substr(0, 500);
  EXPECT_EQ(listed.zones_size(), total);
}

// Issue 25: a hundred zones of the maximum 1000 vertices were a 3.3 MB reply that took 24 MB of
// the server's memory to build (the hostile program found it): a page also ends at a vertex
// budget, and every zone still comes once.
TEST(PagingTest, APageOfZonesEndsAtItsVertexBudget) {
  test::TempDir dir("paging-zone-vertices");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  const int per_zone = 1000, total = 45;
  for (int k = 0; k < total; ++k) {
    zones::Zone zone{absl::StrFormat("big-%02d", k), {}, {}, {}};
    for (int v = 0; v < per_zone; ++v) {
      const double angle = 2 * M_PI * v / per_zone;
      zone.polygon.push_back({10.0 * k + std::cos(angle), std::sin(angle)});
    }
    ASSERT_TRUE(server->store().zones().CreateZone(zone).ok());
  }
  auto fleet = v1::Fleet::NewStub(test::PlainChannel(server->port()));
  v1::ListZonesRequest request;
  std::vector<std::string> ids;
  int pages = 0;
  do {
    grpc::ClientContext context;
    context.AddMetadata("authorization", absl::StrCat("Bearer ", kViewerToken));
    v1::ListZonesResponse page;
    ASSERT_TRUE(fleet->ListZones(&context, request, &page).ok());
    int64_t vertices = 0;
    for (const v1::Zone& z : page.zones()) {
      ids.push_back(z.id());
      vertices += z.polygon_size();
    }
    EXPECT_LE(vertices, rpc::kMaxZonePageVertices);
    EXPECT_GE(page.zones_size(), 1);
    request.set_page_token(page.next_page_token());
    ASSERT_LT(++pages, 10);
  } while (!request.page_token().empty());
  EXPECT_EQ(pages, 3);  // 20, 20 and 5 zones
  ASSERT_EQ(static_cast<int>(ids.size()), total);
  for (int k = 0; k < total; ++k) EXPECT_EQ(ids[k], absl::StrFormat("big-%02d", k));
}

// Pages of a list through `call(request, &page)` until the last: every item's key in order, and
// each page checked against `max`.
template <class Request, class Response, class Call, class Keys>
std::vector<std::string> ReadAll(Request request, Call call, Keys keys_of, int64_t max,
                                 int* pages) {
  std::vector<std::string> keys;
  *pages = 0;
  do {
    Response page;
    const grpc::Status status = call(request, &page);
    EXPECT_TRUE(status.ok()) << status.error_message();
    if (!status.ok()) break;
    const std::vector<std::string> these = keys_of(page);
    EXPECT_LE(static_cast<int64_t>(these.size()), max);
    keys.insert(keys.end(), these.begin(), these.end());
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty() && ++*pages < 1000);
  ++*pages;
  return keys;
}

// Issue 25: every other list a client can ask for answers one page at most too. Each is filled
// past its maximum, asked for far more than it, read page by page, and listed whole by uwbctl.
TEST(PagingTest, EveryListAnswersAtMostItsMaximumAndPagesThroughTheRest) {
  test::TempDir dir("paging-lists");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  const int devices = static_cast<int>(rpc::kMaxDevicePage) + 7;
  for (int k = 0; k < devices; ++k) {
    Device d;
    d.id = absl::StrFormat("D%04d", k);
    d.role = k % 2 == 0 ? DeviceRole::kAnchor : DeviceRole::kTag;
    if (d.role == DeviceRole::kAnchor) d.position = Position3{1.0 * k, 0, 2};
    ASSERT_TRUE(server->store().fleet().CreateDevice(d).ok());
  }
  const int jobs = static_cast<int>(rpc::kMaxJobPage) + 3;
  for (int k = 0; k < jobs; ++k) {
    ASSERT_TRUE(server->store().calibrations().CreateJob(calibration::Method::kPaper, "{}").ok());
  }
  const int events = static_cast<int>(rpc::kMaxZoneEventPage) + 11;
  ASSERT_TRUE(server->store().zones().CreateZone({"z", {{0, 0}, {1, 0}, {1, 1}}, {}, {}}).ok());
  std::vector<zones::ZoneEvent> stored;
  for (int k = 0; k < events; ++k) {
    // Pairs of events at one time: the cursor must tell them apart by id.
    zones::ZoneEvent e;
    e.zone = "z";
    e.tag = "T1";
    e.kind = k % 2 ? zones::EventKind::kExit : zones::EventKind::kEnter;
    e.time_ns = e.confirmed_ns = 1'000'000 + k / 2;
    stored.push_back(e);
  }
  ASSERT_TRUE(server->store().zones().AppendEvents(stored).ok());
  auto fleet = v1::Fleet::NewStub(test::PlainChannel(server->port()));
  auto calibration = v1::Calibration::NewStub(test::PlainChannel(server->port()));
  const auto viewer = [](grpc::ClientContext& context) {
    context.AddMetadata("authorization", absl::StrCat("Bearer ", kViewerToken));
  };
  int pages = 0;

  v1::ListDevicesRequest all_devices;
  all_devices.set_limit(1'000'000);  // coerced to the maximum
  const std::vector<std::string> device_ids =
      ReadAll<v1::ListDevicesRequest, v1::ListDevicesResponse>(
          all_devices,
          [&](const auto& r, auto* page) {
            grpc::ClientContext context;
            viewer(context);
            return fleet->ListDevices(&context, r, page);
          },
          [](const v1::ListDevicesResponse& page) {
            std::vector<std::string> ids;
            for (const v1::Device& d : page.devices()) ids.push_back(d.id());
            return ids;
          },
          rpc::kMaxDevicePage, &pages);
  EXPECT_EQ(pages, 2);
  ASSERT_EQ(static_cast<int>(device_ids.size()), devices);
  for (int k = 0; k < devices; ++k) EXPECT_EQ(device_ids[k], absl::StrFormat("D%04d", k));
  v1::ListDevicesRequest anchors_by_three;  // a filter and a small page together
  anchors_by_three.set_role(v1::DEVICE_ROLE_ANCHOR);
  anchors_by_three.set_limit(3);
  const std::vector<std::string> anchor_ids =
      ReadAll<v1::ListDevicesRequest, v1::ListDevicesResponse>(
          anchors_by_three,
          [&](const auto& r, auto* page) {
            grpc::ClientContext context;
            viewer(context);
            return fleet->ListDevices(&context, r, page);
          },
          [](const v1::ListDevicesResponse& page) {
            std::vector<std::string> ids;
            for (const v1::Device& d : page.devices()) ids.push_back(d.id());
            return ids;
          },
          3, &pages);
  EXPECT_EQ(static_cast<int>(anchor_ids.size()), (devices + 1) / 2);

  v1::ListJobsRequest all_jobs;
  all_jobs.set_limit(INT32_MAX);
  const std::vector<std::string> job_ids = ReadAll<v1::ListJobsRequest, v1::ListJobsResponse>(
      all_jobs,
      [&](const auto& r, auto* page) {
        grpc::ClientContext context;
        viewer(context);
        return calibration->ListJobs(&context, r, page);
      },
      [](const v1::ListJobsResponse& page) {
        std::vector<std::string> ids;
        for (const v1::CalibrationJob& j : page.jobs()) ids.push_back(absl::StrCat(j.job_id()));
        return ids;
      },
      rpc::kMaxJobPage, &pages);
  EXPECT_EQ(pages, 2);
  ASSERT_EQ(static_cast<int>(job_ids.size()), jobs);
  for (int k = 0; k < jobs; ++k) EXPECT_EQ(job_ids[k], absl::StrCat(jobs - k));  // newest first

  const std::vector<std::string> event_ids =
      ReadAll<v1::ListZoneEventsRequest, v1::ListZoneEventsResponse>(
          v1::ListZoneEventsRequest(),
          [&](const auto& r, auto* page) {
            grpc::ClientContext context;
            viewer(context);
            return fleet->ListZoneEvents(&context, r, page);
          },
          [](const v1::ListZoneEventsResponse& page) {
            std::vector<std::string> ids;
            for (const v1::ZoneEvent& e : page.events()) ids.push_back(absl::StrCat(e.id()));
            return ids;
          },
          rpc::kMaxZoneEventPage, &pages);
  EXPECT_EQ(pages, 2);
  ASSERT_EQ(static_cast<int>(event_ids.size()), events);
  for (int k = 0; k < events; ++k) EXPECT_EQ(event_ids[k], absl::StrCat(k + 1));

  // A token of one list is no token of another.
  {
    v1::ListDevicesRequest wrong;
    wrong.set_page_token(rpc::PairPageToken(rpc::PageKind::kJobs, 5, 0));
    grpc::ClientContext context;
    viewer(context);
    v1::ListDevicesResponse page;
    EXPECT_EQ(fleet->ListDevices(&context, wrong, &page).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);
  }

  // uwbctl reads every page.
  const std::string prefix = absl::StrCat(UWBCTL_BINARY, " --server 127.0.0.1:", server->port(),
                                          " --token ", kViewerToken, " --json ");
  v1::ListDevicesResponse listed;
  const std::string out = Output(prefix + "devices list 2>&1");
  ASSERT_TRUE(client::FromCliJson(out, &listed).ok()) << out.substr(0, 300);
  EXPECT_EQ(listed.devices_size(), devices);
  v1::ListJobsResponse listed_jobs;
  const std::string jobs_out = Output(prefix + "calibration list 2>&1");
  ASSERT_TRUE(client::FromCliJson(jobs_out, &listed_jobs).ok()) << jobs_out.substr(0, 300);
  EXPECT_EQ(listed_jobs.jobs_size(), jobs);
  v1::ListZoneEventsResponse listed_events;
  const std::string events_out = Output(prefix + "zones events --from 0 2>&1");
  ASSERT_TRUE(client::FromCliJson(events_out, &listed_events).ok()) << events_out.substr(0, 300);
  EXPECT_EQ(listed_events.events_size(), events);
}

}  // namespace
}  // namespace uwb
