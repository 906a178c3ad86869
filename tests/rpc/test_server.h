// Test support for the gRPC layer: an in-process uwb-server on a free loopback port over a
// real SQLite file in a fresh temp folder, with one token per role. Not thread-safe.
#pragma once

#include <filesystem>
#include <memory>
#include <string>

#include "client/connection.h"
#include "server/uwb_server.h"

namespace uwb::test {

inline constexpr char kGatewayToken[] = "gateway-token-0123456789";
inline constexpr char kOperatorToken[] = "operator-token-0123456789";
inline constexpr char kViewerToken[] = "viewer-token-0123456789";

// A fresh folder under the test temp dir, removed by the destructor.
class TempDir {
 public:
  explicit TempDir(const std::string& name);
  ~TempDir();
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// The tokens above, as an edge::Authorizer, and a default server configuration that requires them.
edge::Authorizer TestAuthorizer();
ServerConfig WithTestTokens();

// Starts the server (port 0 -> a free port) on `dir`/uwb.db unless `config` says otherwise.
std::unique_ptr<UwbServer> StartServer(const TempDir& dir, ServerConfig config = {});

client::Connection ConnectionTo(const UwbServer& server, const std::string& token);

// A TCP port that was free a moment ago (for servers that must restart on the same address).
int FreeLoopbackPort();

}  // namespace uwb::test
