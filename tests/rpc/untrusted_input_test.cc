// Bytes and text a gateway or a stray client may send, through a real server: ids with
// non-ASCII or control characters are rejected with reasons that are valid UTF-8 (or a strict
// client could not parse the ack) and never reach the log raw; bytes that are not a protobuf get
// INVALID_ARGUMENT with a message, on the ingest stream and on ordinary methods.
#include <chrono>
#include <string>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "server/core/printable.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

using std::chrono::seconds;
using test::BatchOf;
using test::GenericCall;
using test::JigSamples;
using test::RawIngest;
using test::StartServer;
using test::TempDir;

constexpr char kIngestMethod[] = "/uwb.v1.Ingest/StreamSamples";
constexpr char kGarbage[] = "\xff\xff\xff\xff garbage";

bool HasRawControl(const std::string& text) {
  return text.find('\r') != std::string::npos || text.find('\x1b') != std::string::npos;
}

// --- 3. UTF-8 and control characters ---------------------------------------------------------

TEST(UntrustedInputTest, NonAsciiAndControlCharactersInIdsAreRejectedWithUtf8Reasons) {
  TempDir dir("untrusted-ids");
  auto server = StartServer(dir);
  std::vector<RangingSample> samples = JigSamples(1, 1);  // 6
  samples[1].initiator =
      "\xc3\x84"
      "0";  // "Ä0"
  samples[3].initiator = "\r\x1b[31mX";
  samples[4].responder = "A\xe2\x80\x8b";  // a zero-width space after "A"

  RawIngest stream(server->port(), "");
  ASSERT_TRUE(stream.Write(BatchOf("gw-1", 1, samples)));
  const std::optional<v1::BatchAck> ack = stream.Read();  // it parsed on the client
  ASSERT_TRUE(ack.has_value()) << stream.Finish().error_message();
  EXPECT_EQ(ack->accepted(), 3u);
  ASSERT_EQ(ack->rejections_size(), 3);
  EXPECT_EQ(ack->rejections(0).index(), 1u);
  EXPECT_EQ(ack->rejections(0).field(), "initiator");
  EXPECT_NE(ack->rejections(0).reason().find("contains '\xc3\x84'"), std::string::npos)
      << ack->rejections(0).reason();
  EXPECT_EQ(ack->rejections(1).index(), 3u);
  EXPECT_EQ(ack->rejections(1).field(), "initiator");
  EXPECT_NE(ack->rejections(1).reason().find("contains '\\r'"), std::string::npos)
      << ack->rejections(1).reason();
  EXPECT_EQ(ack->rejections(2).index(), 4u);
  EXPECT_EQ(ack->rejections(2).field(), "responder");
  for (const v1::SampleRejection& r : ack->rejections()) {
    EXPECT_TRUE(IsValidUtf8(r.reason())) << r.reason();
    EXPECT_FALSE(HasRawControl(r.reason())) << r.reason();
  }
  EXPECT_TRUE(stream.Finish().ok());

  // The client library parses the same acks and keeps the reasons.
  const client::IngestTotals totals =
      test::SendAll(absl::StrCat("127.0.0.1:", server->port()), "", samples, "gw-2");
  EXPECT_EQ(totals.accepted, 3);
  EXPECT_EQ(totals.reconnects, 0);
  ASSERT_EQ(totals.rejections.size(), 3u);
  for (const client::Rejection& r : totals.rejections) EXPECT_TRUE(IsValidUtf8(r.reason));
}

TEST(UntrustedInputTest, AGatewayIdWithAMultiByteCharacterEndsTheStreamWithAUtf8Message) {
  TempDir dir("untrusted-gateway");
  auto server = StartServer(dir);
  // A short id, and one longer than 64 bytes whose 64th byte is inside a two-byte character:
  // the message quotes a prefix, which must not cut that character.
  const std::string too_long = std::string(63, 'g') + "\xc3\x84" + std::string(10, 'g');
  for (const std::string& gateway :
       {std::string("gw-\xc3\x84"), too_long, std::string("gw\r\x1b[2K")}) {
    RawIngest stream(server->port(), "");
    stream.Write(BatchOf(gateway, 1, JigSamples(1, 2)));
    EXPECT_FALSE(stream.Read().has_value());
    const grpc::Status status = stream.Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
    EXPECT_NE(status.error_message().find("gateway_id"), std::string::npos)
        << status.error_message();
    EXPECT_TRUE(IsValidUtf8(status.error_message())) << status.error_message();
    EXPECT_FALSE(HasRawControl(status.error_message())) << status.error_message();
  }
  EXPECT_EQ(*server->store().samples().CountSamples(), 0);
}

// Only the binary shows its log: a gateway id with '\r' and ESC is escaped in every line.
TEST(UntrustedInputTest, ControlCharactersFromAGatewayNeverReachTheLogRaw) {
  TempDir dir("untrusted-log");
  const int port = test::FreeLoopbackPort();
  test::ServerProcess server({"--listen", absl::StrCat("127.0.0.1:", port), "--db",
                              (dir.path() / "uwb.db").string(), "--insecure-no-auth"},
                             dir.path() / "server.log");
  ASSERT_TRUE(server.WaitForLog("event=server.started", seconds(20))) << server.Log();
  {
    RawIngest stream(port, "");
    stream.Write(BatchOf("gw\r\x1b[31mlevel=error event=forged", 1, JigSamples(1, 3)));
    const grpc::Status status = stream.Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  }
  {
    std::vector<RangingSample> samples = JigSamples(1, 4);
    samples[0].initiator = "\r\x1b[31mX";
    RawIngest stream(port, "");
    stream.Write(BatchOf("gw-1", 1, samples));
    EXPECT_TRUE(stream.Finish().ok());
  }
  ASSERT_TRUE(server.WaitForLog("event=ingest.stream_end gateway=gw-1", seconds(20)))
      << server.Log();
  const std::string log = server.Log();
  const std::vector<std::string> ended = test::LinesWith(log, {"event=ingest.stream_end"});
  ASSERT_EQ(ended.size(), 2u) << log;
  EXPECT_NE(ended[0].find("\\r"), std::string::npos) << "the id is shown, escaped: " << ended[0];
  EXPECT_FALSE(HasRawControl(log)) << log;
  EXPECT_TRUE(IsValidUtf8(log));
  // No line was forged: the id's text stays inside the server's own line.
  const std::vector<std::string> forged = test::LinesWith(log, {"event=forged"});
  EXPECT_EQ(forged.size(), 1u) << log;
  for (const std::string& line : forged) EXPECT_EQ(line.rfind("ts=", 0), 0u) << line;
}

// --- 4. Bytes that are not a protobuf --------------------------------------------------------

TEST(UntrustedInputTest, GarbageOnTheIngestStreamIsInvalidArgument) {
  TempDir dir("untrusted-garbage");
  auto server = StartServer(dir);
  GenericCall call(server->port(), kIngestMethod, "");
  ASSERT_TRUE(call.Write(kGarbage));
  EXPECT_FALSE(call.Read().has_value());
  const grpc::Status status = call.Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_NE(status.error_message().find("is not a uwb.v1.SampleBatch"), std::string::npos)
      << status.error_message();
  EXPECT_EQ(*server->store().samples().CountSamples(), 0);
}

TEST(UntrustedInputTest, AStringThatIsNotUtf8IsInvalidArgument) {
  TempDir dir("untrusted-notutf8");
  auto server = StartServer(dir);
  GenericCall call(server->port(), kIngestMethod, "");
  // SampleBatch.gateway_id (field 1, length 3) = "gw\xff": well-formed protobuf, not UTF-8.
  ASSERT_TRUE(call.Write(std::string("\x0a\x03gw\xff", 5)));
  EXPECT_FALSE(call.Read().has_value());
  const grpc::Status status = call.Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_NE(status.error_message().find("is not a uwb.v1.SampleBatch"), std::string::npos)
      << status.error_message();
  EXPECT_TRUE(IsValidUtf8(status.error_message()));
}

TEST(UntrustedInputTest, AValidBatchThenGarbageIsAckedThenInvalidArgument) {
  TempDir dir("untrusted-then-garbage");
  auto server = StartServer(dir);
  GenericCall call(server->port(), kIngestMethod, "");
  ASSERT_TRUE(call.Write(BatchOf("gw-1", 7, JigSamples(1, 5)).SerializeAsString()));
  const std::optional<std::string> bytes = call.Read();
  ASSERT_TRUE(bytes.has_value()) << call.Finish().error_message();
  v1::BatchAck ack;
  ASSERT_TRUE(ack.ParseFromString(*bytes));
  EXPECT_EQ(ack.batch_seq(), 7u);
  EXPECT_EQ(ack.accepted(), 6u);
  call.Write(kGarbage);  // the server may already have ended the call
  EXPECT_FALSE(call.Read().has_value());
  const grpc::Status status = call.Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_NE(status.error_message().find("message 2 of the stream"), std::string::npos)
      << status.error_message();
  EXPECT_EQ(*server->store().samples().CountSamples(), 6) << "the acked batch is kept";
}

TEST(UntrustedInputTest, GarbageToAUnaryMethodIsInvalidArgumentWithAMessage) {
  TempDir dir("untrusted-unary");
  auto with_tokens = StartServer(dir, test::WithTestTokens());
  TempDir open_dir("untrusted-unary-open");
  auto open = StartServer(open_dir);  // AllowAll
  for (const auto& [port, token] :
       {std::pair{with_tokens->port(), test::kOperatorToken}, std::pair{open->port(), ""}}) {
    std::string response;
    const grpc::Status status =
        test::GenericUnary(port, "/uwb.v1.Fleet/ListDevices", token, kGarbage, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << status.error_code() << " " << status.error_message();
    EXPECT_NE(status.error_message().find("/uwb.v1.Fleet/ListDevices"), std::string::npos)
        << status.error_message();
    EXPECT_NE(status.error_message().find("does not parse"), std::string::npos)
        << status.error_message();
  }
  // A well-formed request still works on the same server: the rewrite is for bad bytes only.
  std::string response;
  const grpc::Status fine =
      test::GenericUnary(open->port(), "/uwb.v1.Fleet/ListDevices", "", std::string(), &response);
  EXPECT_TRUE(fine.ok()) << fine.error_message();
}

}  // namespace
}  // namespace uwb
