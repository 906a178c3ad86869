// HTTPS with the same certificate and key as gRPC (made by the openssl CLI for this test): a
// client trusting it gets JSON and the feed; plaintext HTTP is not answered on that port; and
// TLS lets the listener bind beyond loopback.
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/http/http_fixture.h"

namespace uwb {
namespace {

TEST(HttpTlsTest, TheGrpcCertificateServesHttps) {
  test::TempDir dir("http-tls");
  const std::string cert = (dir.path() / "cert.pem").string();
  const std::string key = (dir.path() / "key.pem").string();
  const std::string command = absl::StrCat(
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost -addext "
      "subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout ",
      key, " -out ", cert, " 2>/dev/null");
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  ServerConfig config = test::WithHttp();
  config.tls_cert_path = cert;
  config.tls_key_path = key;
  config.http.listen = "0.0.0.0:0";  // allowed without --allow-insecure-remote: TLS is on
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);

  httplib::SSLClient https("127.0.0.1", server->http_port());
  https.set_ca_cert_path(cert.c_str());
  https.enable_server_certificate_verification(true);
  httplib::Result r = https.Get("/api/v1/positions",
                                {{"Authorization", absl::StrCat("Bearer ", test::kViewerToken)}});
  ASSERT_TRUE(r) << httplib::to_string(r.error());
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->body.rfind(R"({"positions":[],"stats":{)", 0), 0u) << r->body;
  r = https.Get("/api/v1/positions");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);

  // A client that does not trust the certificate, and plaintext, get nothing.
  httplib::SSLClient untrusting("127.0.0.1", server->http_port());
  untrusting.enable_server_certificate_verification(true);
  untrusting.set_ca_cert_path((dir.path() / "none.pem").c_str());
  EXPECT_FALSE(untrusting.Get("/healthz"));
  httplib::Client plain("127.0.0.1", server->http_port());
  plain.set_read_timeout(std::chrono::seconds(2));
  httplib::Result p = plain.Get("/healthz");
  EXPECT_TRUE(!p || p->status != 200);
}

}  // namespace
}  // namespace uwb
