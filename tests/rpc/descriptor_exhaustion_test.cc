// Issue 25, item 2: a flood of connections that uses up the server's file descriptors. Against
// gRPC 1.51 alone, one accept4 failing with EMFILE took the listener down for good (the port
// never accepted again, while health still said SERVING). The real binary runs here with a low
// descriptor limit: the flood is shed, health says NOT_SERVING while it lasts, and once the flood
// ends a gateway connects and its samples are stored. gRPC's connections also leave the HTTP
// listener its share of the descriptors: /healthz answers during the flood.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb {
namespace {

using std::chrono::seconds;

// The descriptors the child may hold: the database, gRPC's own, a few dozen connections.
constexpr int kOpenFilesLimit = 128;

int ConnectTo(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

// GET /healthz on a connection of its own: the status line, or "" when none came in 10 s.
std::string HealthStatusLine(int port) {
  const int fd = ConnectTo(port);
  if (fd < 0) return "";
  timeval t{10, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &t, sizeof t);
  const std::string request = "GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
  send(fd, request.data(), request.size(), MSG_NOSIGNAL);
  std::string reply;
  char buffer[512];
  for (ssize_t n; (n = recv(fd, buffer, sizeof buffer, 0)) > 0;) reply.append(buffer, n);
  close(fd);
  return reply.substr(0, reply.find('\r'));
}

// A sanitizer's runtime needs descriptors of its own (UBSan's type checks, the symbolizer): out
// of them, it reports errors that are not the program's. The guard itself runs in those builds
// (every accept of the other tests passes through it); this test runs in the others.
#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define UWB_SANITIZED_BUILD 1
#endif
#endif

TEST(DescriptorExhaustionTest, AConnectionFloodIsShedAndTheListenerServesAfterIt) {
#ifdef UWB_SANITIZED_BUILD
  GTEST_SKIP() << "a sanitizer build: its runtime fails without descriptors";
#endif
  test::TempDir dir("descriptors");
  test::ServerProcess server({"--listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0", "--db",
                              (dir.path() / "uwb.db").string(), "--insecure-no-auth"},
                             dir.path() / "server.log", kOpenFilesLimit);
  ASSERT_TRUE(server.WaitForLog("event=server.started", seconds(60))) << server.Log();
  if (server.Log().find("accept_guard=on") == std::string::npos) {
    GTEST_SKIP() << "the accept guard is not built into this binary (a sanitizer build)";
  }
  const int port = test::ListeningPort(server.Log());
  ASSERT_GT(port, 0) << server.Log();
  const int http_port = test::ListeningPort(server.Log(), "http");
  ASSERT_GT(http_port, 0) << server.Log();
  const std::string address = absl::StrCat("127.0.0.1:", port);
  ASSERT_EQ(test::SendAll(address, "", test::JigSamples(2, 1), "gw-before").accepted, 12);

  // Four times the limit: the server takes what it can hold, the rest is shed.
  std::vector<int> flood;
  for (int k = 0; k < 4 * kOpenFilesLimit; ++k) {
    const int fd = ConnectTo(port);
    if (fd >= 0) flood.push_back(fd);
  }
  EXPECT_TRUE(server.WaitForLog("out of file descriptors", seconds(60))) << server.Log();
  EXPECT_TRUE(server.WaitForLog("event=server.unhealthy", seconds(60))) << server.Log();
  EXPECT_EQ(HealthStatusLine(http_port), "HTTP/1.1 200 OK") << server.Log();
  for (const int fd : flood) close(fd);

  // Ready again once the server has closed the flood's connections and shed nothing for a
  // while; and the listener is still there: a gateway connects and its samples are stored.
  EXPECT_TRUE(server.WaitForLog("event=server.healthy", seconds(60))) << server.Log();
  const client::IngestTotals after = test::SendAll(address, "", test::JigSamples(2, 2), "gw-after");
  EXPECT_EQ(after.accepted, 12) << server.Log();
  EXPECT_EQ(test::LinesWith(server.Log(), {"Failed accept4"}).size(), 0u) << server.Log();
  for (const std::string& line : test::LinesWith(server.Log(), {"event=server.unhealthy"})) {
    std::printf("%s\n", line.c_str());
  }
  EXPECT_EQ(server.Stop(SIGTERM), 0) << server.Log();
}

}  // namespace
}  // namespace uwb
