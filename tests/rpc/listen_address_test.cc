#include "server/edge/listen_address.h"

#include "gtest/gtest.h"

namespace uwb::rpc {
namespace {

TEST(ListenAddressTest, AcceptsHostPortAndBracketedIpv6) {
  const struct {
    const char* text;
    const char* host;
    int port;
    bool ipv6;
    const char* grpc;
  } cases[] = {
      {"127.0.0.1:50051", "127.0.0.1", 50051, false, "127.0.0.1:50051"},
      {"0.0.0.0:0", "0.0.0.0", 0, false, "0.0.0.0:0"},
      {"localhost:65535", "localhost", 65535, false, "localhost:65535"},
      {"[::1]:50051", "::1", 50051, true, "[::1]:50051"},
      {"[::]:1", "::", 1, true, "[::]:1"},
      {"gw-host.example:00080", "gw-host.example", 80, false, "gw-host.example:80"},
  };
  for (const auto& c : cases) {
    absl::StatusOr<edge::ListenAddress> a = edge::ParseListenAddress(c.text);
    ASSERT_TRUE(a.ok()) << c.text << ": " << a.status();
    EXPECT_EQ(a->host, c.host);
    EXPECT_EQ(a->port, c.port);
    EXPECT_EQ(a->ipv6, c.ipv6);
    EXPECT_EQ(a->ToString(), c.grpc);
  }
}

TEST(ListenAddressTest, RefusesWhatGrpcWouldMisreadNamingFlagValueAndRule) {
  const struct {
    const char* text;
    const char* why;
  } cases[] = {
      {"127.0.0.1:70000", "port 70000 is out of range"},
      {"127.0.0.1:655350", "out of range"},
      {"0.0.0.0:", "the port is empty"},
      {":50051", "the host is empty"},
      {"127.0.0.1", "no ':port'"},
      {"", "no ':port'"},
      {"127.0.0.1:-1", "is not a number"},
      {"127.0.0.1:+80", "is not a number"},
      {"127.0.0.1: 80", "is not a number"},
      {"::1:50051", "an IPv6 address needs brackets"},
      {"[::1:50051", "no closing ']'"},
      {"[::1]50051", "no ':port'"},
      {"[localhost]:1", "is not an IPv6 address"},
      {"unix:/tmp/s:1", "an IPv6 address needs brackets"},
      {"gw/host:1", "'gw/host' is not an IPv4 address or a host name"},
      {"gw host:1", "'gw host' is not an IPv4 address or a host name"},
  };
  for (const auto& c : cases) {
    absl::StatusOr<edge::ListenAddress> a = edge::ParseListenAddress(c.text);
    ASSERT_FALSE(a.ok()) << c.text << " was accepted";
    EXPECT_EQ(a.status().code(), absl::StatusCode::kInvalidArgument);
    const std::string message(a.status().message());
    EXPECT_NE(message.find(std::string("--listen '") + c.text + "'"), std::string::npos) << message;
    EXPECT_NE(message.find(c.why), std::string::npos) << message;
    EXPECT_NE(message.find("port 0..65535"), std::string::npos) << message;
  }
}

TEST(ListenAddressTest, LoopbackIs127Slash8AndColonColon1AndLocalhost) {
  for (const char* text : {"127.0.0.1:1", "127.255.0.9:1", "localhost:1", "LocalHost:1", "[::1]:1",
                           "[::ffff:127.0.0.1]:1"}) {
    EXPECT_TRUE(edge::ParseListenAddress(text)->IsLoopback()) << text;
  }
  for (const char* text :
       {"0.0.0.0:1", "[::]:1", "10.0.0.1:1", "128.0.0.1:1", "126.0.0.1:1", "[::2]:1",
        "[::ffff:10.0.0.1]:1", "gateway.local:1", "localhost.evil.example:1"}) {
    EXPECT_FALSE(edge::ParseListenAddress(text)->IsLoopback()) << text;
  }
}

}  // namespace
}  // namespace uwb::rpc
