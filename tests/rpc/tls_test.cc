// TLS with a self-signed certificate made by the openssl CLI for this test.
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "gtest/gtest.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

grpc::Status Health(const client::Connection& c) {
  auto channel = client::MakeChannel(c);
  if (!channel.ok()) return grpc::Status(grpc::StatusCode::INTERNAL, "no channel");
  auto stub = grpc::health::v1::Health::NewStub(*channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::health::v1::HealthCheckResponse response;
  return stub->Check(&context, {}, &response);
}

TEST(TlsTest, SelfSignedCertificateServesHealthAndIngest) {
  test::TempDir dir("tls");
  const std::string cert = (dir.path() / "cert.pem").string();
  const std::string key = (dir.path() / "key.pem").string();
  const std::string command = absl::StrCat(
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost -addext "
      "subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout ",
      key, " -out ", cert, " 2>/dev/null");
  ASSERT_EQ(std::system(command.c_str()), 0) << command;

  ServerConfig config;
  config.tls_cert_path = cert;
  config.tls_key_path = key;
  config.auth = test::TestAuthorizer();
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);

  client::Connection tls = test::ConnectionTo(*server, test::kGatewayToken);
  tls.tls_ca_path = cert;
  const grpc::Status health = Health(tls);
  EXPECT_TRUE(health.ok()) << health.error_message();

  client::GatewayOptions options;
  options.gateway_id = "gw-tls";
  options.max_reconnects = 2;
  client::GatewayStream stream(tls, options);
  sim::JigParams jig{.devices = 3, .distance_m = 2, .samples_per_pair = 100};
  for (const RangingSample& s : sim::SimulateJig(jig, {}, {}, 3).samples) {
    ASSERT_TRUE(stream.Add(s).ok());
  }
  ASSERT_TRUE(stream.Close().ok());
  EXPECT_EQ(stream.totals().accepted, 300);

  // A plaintext client cannot talk to the TLS port.
  const client::Connection plain = test::ConnectionTo(*server, test::kGatewayToken);
  EXPECT_EQ(Health(plain).error_code(), grpc::StatusCode::UNAVAILABLE);
}

TEST(TlsTest, HalfAConfigurationIsRefused) {
  test::TempDir dir("tls-half");
  ServerConfig config;
  config.listen = "127.0.0.1:0";
  config.store.path = (dir.path() / "uwb.db").string();
  config.tls_cert_path = "/some/cert.pem";
  absl::StatusOr<std::unique_ptr<UwbServer>> server = UwbServer::Start(config);
  ASSERT_FALSE(server.ok());
  EXPECT_NE(server.status().message().find("both --tls-cert and --tls-key"), std::string::npos);
}

}  // namespace
}  // namespace uwb
