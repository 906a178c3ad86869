// Issue 25, item 3: read routes whose answers grew with the data. A track of 501 k fixes was
// one 95 MB answer (5.5 GB peak in the server over HTTP; uwbctl refused it, over its 64 MB
// message limit); every zone with every vertex was one 28.5 MB answer. Now each call answers at
// most one page with a token for the next, and uwbctl follows the pages. A real in-process
// server on loopback, its real SQLite file, and the real uwbctl binary.
#include "server/rpc/paging.h"

#include <chrono>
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

}  // namespace
}  // namespace uwb
