// What a hostile or broken client sends to the HTTP edge of a real in-process server, over raw
// sockets so that nothing in between cleans it up: header bytes no token has, on every kind of
// route, with and without authentication. After each the process must still answer, and the
// answer must say what was wrong without echoing the raw bytes back.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/http/http_fixture.h"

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
  RawHttpReply reply;
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return reply;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    close(fd);
    return reply;
  }
  size_t sent = 0;
  while (sent < request.size()) {
    const ssize_t n = send(fd, request.data() + sent, request.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;
    sent += static_cast<size_t>(n);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  char buffer[4096];
  while (std::chrono::steady_clock::now() < deadline) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 100) <= 0) continue;
    const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
    if (n <= 0) break;
    reply.text.append(buffer, static_cast<size_t>(n));
  }
  close(fd);
  if (reply.text.rfind("HTTP/1.1 ", 0) == 0 && reply.text.size() >= 12) {
    reply.answered = true;
    reply.status = std::stoi(reply.text.substr(9, 3));
  }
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
      EXPECT_EQ(reply.status, 401) << reply.text;
      EXPECT_THAT(reply.text, HasSubstr("Authorization header"));
      EXPECT_THAT(reply.text, HasSubstr("printable ASCII"));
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

INSTANTIATE_TEST_SUITE_P(AuthOnAndOff, HostileHttpTest, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& info) {
                           return info.param ? "WithTokens" : "InsecureNoAuth";
                         });

}  // namespace
}  // namespace uwb
