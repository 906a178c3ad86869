// Issue 25, item 6: a string field with bytes that are not UTF-8 made protobuf write a raw
// "[libprotobuf ERROR]" line for every call, as fast as a client could send them. The real
// binary now routes protobuf's lines into its own log, at most one a minute with the count of
// those left out; and the HTTP edge refuses such ids before any message is built.
#include <string>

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

}  // namespace
}  // namespace uwb
