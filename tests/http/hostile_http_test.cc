// What a hostile or broken client sends to the HTTP edge of a real in-process server, over raw
// sockets so that nothing in between cleans it up: header bytes no token has, on every kind of
// route, with and without authentication. After each the process must still answer, and the
// answer must say what was wrong without echoing the raw bytes back.

#include <chrono>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/http/http_fixture.h"
#include "tests/util/raw_socket.h"
#include "uwb/v1/positioning.pb.h"
#include "uwb/v1/zones.pb.h"

namespace uwb {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

struct RawHttpReply {
  bool answered = false;  // a status line came back before the connection ended
  int status = 0;
  std::string text;  // everything the server sent
};

// Writes `request` to 127.0.0.1:`port` as it is and reads until the server closes the connection
// (every request here says Connection: close) or 30 s pass (a bound against a hang only).
RawHttpReply RawHttp(int port, const std::string& request) {
  test::RawSocket socket(port);
  RawHttpReply reply;
  if (!socket.connected()) return reply;
  socket.Send(request);  // a server that answers before reading it all may stop reading
  socket.ReadUntilClosed(std::chrono::seconds(30));
  reply.text = socket.received();
  reply.status = socket.status();
  reply.answered = reply.status != 0;
  return reply;
}

std::string Get(const std::string& path, const std::string& authorization) {
  return absl::StrCat("GET ", path,
                      " HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: ", authorization,
                      "\r\nConnection: close\r\n\r\n");
}

class HostileHttpTest : public ::testing::TestWithParam<bool> {};

// Issue 25, item 1: such a header was passed on to gRPC as metadata, whose assertion aborted
// the process (exit 134), with --auth-tokens and with --insecure-no-auth alike.
TEST_P(HostileHttpTest, AnAuthorizationHeaderWithBytesNoTokenHasIsRefusedAndTheServerLives) {
  test::TempDir dir("hostile_http_auth");
  ServerConfig config = test::WithHttp();
  if (!GetParam()) config.auth = edge::Authorizer::AllowAll();  // --insecure-no-auth
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const std::vector<std::string> bad_values = {
      "Bearer t\xc3\xa9st", "Bearer \x01", "Bearer a\x7f", "Bearer \xff\xfe", "Bearer a\tb",
  };
  const std::vector<std::string> routes = {
      "/api/v1/devices", "/api/v1/positions",          "/api/v1/calibration/jobs",
      "/api/v1/zones",   "/api/v1/positions/T0/track", "/metrics"};
  for (const std::string& value : bad_values) {
    for (const std::string& route : routes) {
      SCOPED_TRACE(absl::StrCat(route, " with a bad byte, auth ", GetParam() ? "on" : "off"));
      const RawHttpReply reply = RawHttp(server->http_port(), Get(route, value));
      ASSERT_TRUE(reply.answered) << "no answer: the server may have died";
      if (value.find_first_of("\x01\x7f") != std::string::npos) {
        // A control byte other than TAB is not HTTP at all: the parser refuses the request.
        EXPECT_EQ(reply.status, 400) << reply.text;
        EXPECT_THAT(reply.text, HasSubstr("a header value holds a byte HTTP does not allow"));
      } else {
        EXPECT_EQ(reply.status, 401) << reply.text;
        EXPECT_THAT(reply.text, HasSubstr("Authorization header"));
        EXPECT_THAT(reply.text, HasSubstr("printable ASCII"));
      }
      for (const char byte : {'\x01', '\x7f', '\xff', '\xc3'}) {
        EXPECT_THAT(reply.text, Not(HasSubstr(std::string(1, byte)))) << "raw bytes echoed";
      }
    }
  }
  // Still serving, and a good token still works.
  const RawHttpReply healthy = RawHttp(
      server->http_port(), Get("/api/v1/devices", absl::StrCat("Bearer ", test::kViewerToken)));
  EXPECT_EQ(healthy.status, 200) << healthy.text;
}

// Issue 25, item 3: the zones and a track come a page at a time over HTTP as well, the next
// page named by next_page_token; a token the server did not give is a 400 naming it.
TEST(HttpPagingTest, ZonesAndTracksArePagedWithTheirNextPageToken) {
  test::TempDir dir("http_paging");
  auto server = test::StartServer(dir, test::WithHttp());
  ASSERT_NE(server, nullptr);
  for (const char* id : {"a", "b", "c"}) {
    ASSERT_TRUE(server->store().zones().CreateZone({id, {{0, 0}, {1, 0}, {1, 1}}, {}, {}}).ok());
  }
  std::vector<PositionFix> fixes;
  for (int k = 0; k < 5; ++k) {
    PositionFix f;
    f.tag = "T0";
    f.time_ns = 1'000'000 + k;
    f.anchors_used = 4;
    f.quality = "good";
    fixes.push_back(f);
  }
  ASSERT_TRUE(server->store().positions().Append(fixes).ok());
  const auto get = [&](const std::string& path) {
    httplib::Result r = test::HttpGet(*server, path, test::kViewerToken);
    EXPECT_TRUE(r) << path;
    return r ? std::make_pair(r->status, r->body) : std::make_pair(0, std::string());
  };
  const auto [status, first] = get("/api/v1/zones?limit=2");
  ASSERT_EQ(status, 200) << first;
  const auto zones = test::Parse<v1::ListZonesResponse>(first);
  ASSERT_EQ(zones.zones_size(), 2);
  ASSERT_FALSE(zones.next_page_token().empty());
  const auto rest = test::Parse<v1::ListZonesResponse>(
      get("/api/v1/zones?page_token=" + zones.next_page_token()).second);
  ASSERT_EQ(rest.zones_size(), 1);
  EXPECT_EQ(rest.zones(0).id(), "c");
  EXPECT_TRUE(rest.next_page_token().empty());

  std::string token;
  int fixes_read = 0;
  for (int pages = 0; pages < 10; ++pages) {
    const auto [code, body] =
        get("/api/v1/positions/T0/track?limit=2" + (token.empty() ? "" : "&page_token=" + token));
    ASSERT_EQ(code, 200) << body;
    const auto page = test::Parse<v1::GetTrackResponse>(body);
    fixes_read += page.positions_size();
    token = page.next_page_token();
    if (token.empty()) break;
  }
  EXPECT_EQ(fixes_read, 5);
  const auto [bad, message] = get("/api/v1/zones?page_token=nonsense");
  EXPECT_EQ(bad, 400);
  EXPECT_THAT(message, HasSubstr("page_token 'nonsense'"));
}

// Issue 25, item 6: a repeated parameter silently took its first value, and error texts echoed
// the request's raw bytes (0xff) back.
TEST(HostileHttpQueryTest, RepeatedParametersAreRefusedAndErrorsEchoNoRawBytes) {
  test::TempDir dir("hostile_http_query");
  auto server = test::StartServer(dir, test::WithHttp());
  ASSERT_NE(server, nullptr);
  const std::string bearer = absl::StrCat("Bearer ", test::kViewerToken);
  const RawHttpReply twice =
      RawHttp(server->http_port(), Get("/api/v1/positions/T0/track?from=1&from=2", bearer));
  EXPECT_EQ(twice.status, 400) << twice.text;
  EXPECT_THAT(twice.text, HasSubstr("'from' is given more than once"));
  const RawHttpReply zones =
      RawHttp(server->http_port(), Get("/api/v1/zones?limit=1&limit=2", bearer));
  EXPECT_EQ(zones.status, 400) << zones.text;
  // A list parameter may repeat: device-config's device (no job is active: a 400 that is not
  // about the repetition) and the feed's tag_id.
  const RawHttpReply devices = RawHttp(
      server->http_port(), Get("/api/v1/calibration/device-config?device=A1&device=A2", bearer));
  EXPECT_TRUE(devices.answered) << devices.text;
  EXPECT_THAT(devices.text, Not(HasSubstr("more than once")));
  test::FeedReader feed(*server, "/api/v1/feed?tag_id=T0&tag_id=T1", test::kViewerToken);
  EXPECT_TRUE(feed.WaitFor(
      [](const std::vector<test::FeedEvent>& events) {
        return !events.empty() && events[0].name == "subscribed";
      },
      test::kWaitLimit))
      << feed.status() << " " << feed.unparsed();
  // A path with a byte that is not UTF-8: the 404 names it escaped.
  const RawHttpReply raw = RawHttp(server->http_port(), Get("/api/v1/nope\xff", bearer));
  EXPECT_TRUE(raw.answered) << raw.text;
  EXPECT_EQ(raw.text.find('\xff'), std::string::npos) << "raw 0xff echoed";
}

INSTANTIATE_TEST_SUITE_P(AuthOnAndOff, HostileHttpTest, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& info) {
                           return info.param ? "WithTokens" : "InsecureNoAuth";
                         });

}  // namespace
}  // namespace uwb
