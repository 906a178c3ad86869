#include "tests/rpc/test_server.h"

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <random>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"

namespace uwb::test {

TempDir::TempDir(const std::string& name) {
  std::random_device random;
  path_ = std::filesystem::path(::testing::TempDir()) /
          absl::StrCat(name, "-", getpid(), "-", random());
  std::filesystem::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ignored;
  std::filesystem::remove_all(path_, ignored);
}

edge::Authorizer TestAuthorizer() {
  return edge::Authorizer::FromTokens({{kGatewayToken, {edge::Role::kGateway, "gw"}},
                                       {kOperatorToken, {edge::Role::kOperator, "op"}},
                                       {kViewerToken, {edge::Role::kViewer, "viewer"}}});
}

ServerConfig WithTestTokens() {
  ServerConfig config;
  config.auth = TestAuthorizer();
  return config;
}

std::unique_ptr<UwbServer> StartServer(const TempDir& dir, ServerConfig config) {
  if (config.listen == ServerConfig().listen) config.listen = "127.0.0.1:0";
  if (config.store.path == storage::StoreOptions().path) {
    config.store.path = (dir.path() / "uwb.db").string();
  }
  absl::StatusOr<std::unique_ptr<UwbServer>> server = UwbServer::Start(config);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? std::move(*server) : nullptr;
}

client::Connection ConnectionTo(const UwbServer& server, const std::string& token) {
  client::Connection c;
  c.server = absl::StrCat("127.0.0.1:", server.port());
  c.token = token;
  return c;
}

int FreeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  socklen_t length = sizeof address;
  bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address);
  getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length);
  close(fd);
  return ntohs(address.sin_port);
}

}  // namespace uwb::test
