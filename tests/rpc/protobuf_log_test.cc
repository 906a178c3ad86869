// Issue 25, item 6, what the real binary logs about hostile calls. A string field with bytes
// that are not UTF-8 made protobuf write a raw
// "[libprotobuf ERROR]" line for every call, as fast as a client could send them. The real
// binary now routes protobuf's lines into its own log, at most one a minute with the count of
// those left out; and the HTTP edge refuses such ids before any message is built.
#include <sys/stat.h>

#include <fstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb {
namespace {

using std::chrono::seconds;

TEST(ProtobufLogTest, ProtobufsLinesAreOursAndRateLimited) {
  test::TempDir dir("protobuf-log");
  test::ServerProcess server(
      {"--listen", "127.0.0.1:0", "--db", (dir.path() / "uwb.db").string(), "--insecure-no-auth"},
      dir.path() / "server.log");
  ASSERT_TRUE(server.WaitForLog("event=server.started", seconds(60))) << server.Log();
  const int port = test::ListeningPort(server.Log());
  ASSERT_GT(port, 0);
  auto fleet = v1::Fleet::NewStub(test::PlainChannel(port));
  constexpr int kCalls = 20;
  for (int k = 0; k < kCalls; ++k) {
    v1::GetDeviceRequest request;
    request.set_id(absl::StrCat("A\xff\xfe", k));  // not UTF-8
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + test::kCallDeadline);
    v1::Device device;
    EXPECT_FALSE(fleet->GetDevice(&context, request, &device).ok());
  }
  // A good call after them: every bad one has been parsed (and logged) by then.
  {
    v1::GetDeviceRequest request;
    request.set_id("A0");
    grpc::ClientContext context;
    v1::Device device;
    EXPECT_EQ(fleet->GetDevice(&context, request, &device).error_code(),
              grpc::StatusCode::NOT_FOUND);
  }
  const std::string log = server.Log();
  EXPECT_EQ(test::LinesWith(log, {"[libprotobuf"}).size(), 0u) << log;
  const size_t ours = test::LinesWith(log, {"event=protobuf.log"}).size();
  EXPECT_GE(ours, 1u) << log;
  EXPECT_LE(ours, 1u) << log;
  EXPECT_EQ(server.Stop(SIGTERM), 0) << server.Log();
}

// A refusal in a service of a call the HTTP edge made said peer=unknown (the in-process
// channel's): it names the HTTP client now; a remote gRPC caller cannot claim an HTTP peer.
TEST(ProtobufLogTest, RefusalsOfHttpCallsNameTheHttpClient) {
  test::TempDir dir("http-peer-log");
  const std::string tokens = (dir.path() / "tokens").string();
  std::ofstream(tokens) << "viewer viewer-token-0123456789 screen\n";
  chmod(tokens.c_str(), 0600);
  test::ServerProcess server({"--listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0", "--db",
                              (dir.path() / "uwb.db").string(), "--auth-tokens", tokens},
                             dir.path() / "server.log");
  ASSERT_TRUE(server.WaitForLog("event=server.started", seconds(60))) << server.Log();
  httplib::Client http("127.0.0.1", test::ListeningPort(server.Log(), "http"));
  httplib::Result r =
      http.Post("/api/v1/devices", {{"Authorization", "Bearer viewer-token-0123456789"}},
                R"({"id":"A1","role":"DEVICE_ROLE_ANCHOR"})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  // The same metadata from a remote gRPC client is not believed (another reason: the log has one
  // line a second per reason).
  auto fleet = v1::Fleet::NewStub(test::PlainChannel(test::ListeningPort(server.Log())));
  grpc::ClientContext context;
  context.AddMetadata("authorization", "Bearer not-a-token-0123456789");
  context.AddMetadata("uwb-http-peer", "10.9.8.7:1");
  v1::CreateDeviceRequest request;
  request.mutable_device()->set_id("A2");
  v1::Device created;
  EXPECT_EQ(fleet->CreateDevice(&context, request, &created).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  ASSERT_TRUE(server.WaitForLog("peer=ipv4:127.0.0.1", seconds(20))) << server.Log();
  const std::string log = server.Log();
  EXPECT_EQ(
      test::LinesWith(log, {"event=auth.failed", "peer=http:127.0.0.1:", "reason=role_not_allowed"})
          .size(),
      1u)
      << log;
  EXPECT_EQ(log.find("10.9.8.7"), std::string::npos) << log;
  EXPECT_EQ(log.find("peer=unknown"), std::string::npos) << log;
  EXPECT_EQ(server.Stop(SIGTERM), 0) << server.Log();
}

}  // namespace
}  // namespace uwb
