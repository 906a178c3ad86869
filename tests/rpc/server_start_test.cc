// UwbServer::Start's checks of its configuration, in process: the listen address, the TLS files
// (checked with OpenSSL before gRPC sees them) and plaintext on non-loopback addresses.
#include <cstdlib>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

// A self-signed certificate and its key, made by the openssl CLI.
void MakePair(const test::TempDir& dir, const std::string& name) {
  const std::string command =
      absl::StrCat("openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost -keyout ",
                   (dir.path() / (name + ".key")).string(), " -out ",
                   (dir.path() / (name + ".pem")).string(), " 2>/dev/null");
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
}

ServerConfig Config(const test::TempDir& dir) {
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.store.path = (dir.path() / "uwb.db").string();
  return config;
}

std::string StartError(const ServerConfig& config) {
  absl::StatusOr<std::unique_ptr<UwbServer>> server = UwbServer::Start(config);
  return server.ok() ? "started" : std::string(server.status().message());
}

TEST(ServerStartTest, TlsKeyOfAnotherCertificateIsNamedNotReportedAsAddressInUse) {
  test::TempDir dir("start-tls");
  MakePair(dir, "a");
  MakePair(dir, "b");
  ServerConfig config = Config(dir);
  config.tls_cert_path = (dir.path() / "a.pem").string();
  config.tls_key_path = (dir.path() / "b.key").string();
  const std::string error = StartError(config);
  EXPECT_NE(error.find(absl::StrCat("--tls-key '", config.tls_key_path,
                                    "' is not the key of the certificate in --tls-cert '",
                                    config.tls_cert_path, "'")),
            std::string::npos)
      << error;

  config.tls_key_path = (dir.path() / "a.key").string();
  EXPECT_EQ(StartError(config), "started") << "the matching pair";
}

TEST(ServerStartTest, UnreadableOrNonPemTlsFilesAreNamed) {
  test::TempDir dir("start-pem");
  MakePair(dir, "a");
  const std::string cert = (dir.path() / "a.pem").string();
  const std::string key = (dir.path() / "a.key").string();
  const std::string garbage = (dir.path() / "garbage.pem").string();
  std::ofstream(garbage) << "not a pem file\n";
  const struct {
    std::string cert, key, expected;
  } cases[] = {
      {"/nonexistent/cert.pem", key, "--tls-cert '/nonexistent/cert.pem' cannot be read"},
      {cert, "/nonexistent/key.pem", "--tls-key '/nonexistent/key.pem' cannot be read"},
      {garbage, key, absl::StrCat("--tls-cert '", garbage, "' is not a PEM certificate")},
      {cert, garbage, absl::StrCat("--tls-key '", garbage, "' is not an unencrypted PEM")},
      {key, key, absl::StrCat("--tls-cert '", key, "' is not a PEM certificate")},
      {cert, cert, absl::StrCat("--tls-key '", cert, "' is not an unencrypted PEM")},
  };
  for (const auto& c : cases) {
    ServerConfig config = Config(dir);
    config.tls_cert_path = c.cert;
    config.tls_key_path = c.key;
    const std::string error = StartError(config);
    EXPECT_NE(error.find(c.expected), std::string::npos) << error;
  }
}

TEST(ServerStartTest, ListenAddressIsCheckedBeforeTheStoreOpens) {
  test::TempDir dir("start-listen");
  ServerConfig config = Config(dir);
  config.listen = "127.0.0.1:70000";
  const std::string error = StartError(config);
  EXPECT_NE(error.find("--listen '127.0.0.1:70000' is not accepted: port 70000 is out of range"),
            std::string::npos)
      << error;
  EXPECT_FALSE(std::filesystem::exists(config.store.path));
}

TEST(ServerStartTest, NonLoopbackNeedsTlsOrAllowInsecureRemote) {
  test::TempDir dir("start-remote");
  MakePair(dir, "a");
  ServerConfig config = Config(dir);
  config.listen = "0.0.0.0:0";
  EXPECT_NE(StartError(config).find("'0.0.0.0:0' is not a loopback address"), std::string::npos);
  config.allow_insecure_remote = true;
  EXPECT_EQ(StartError(config), "started");
  config.allow_insecure_remote = false;
  config.tls_cert_path = (dir.path() / "a.pem").string();
  config.tls_key_path = (dir.path() / "a.key").string();
  EXPECT_EQ(StartError(config), "started") << "TLS on every interface is fine";
}

TEST(ServerStartTest, PortInUseIsReportedAsSuch) {
  test::TempDir dir("start-inuse");
  auto first = test::StartServer(dir);
  ASSERT_NE(first, nullptr);
  test::TempDir other("start-inuse-b");
  ServerConfig config = Config(other);
  config.listen = absl::StrCat("127.0.0.1:", first->port());
  const std::string error = StartError(config);
  EXPECT_NE(error.find(absl::StrCat("cannot listen on --listen '", config.listen,
                                    "': address already in use")),
            std::string::npos)
      << error;
}

}  // namespace
}  // namespace uwb
