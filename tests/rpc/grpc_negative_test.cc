// What a broken or hostile client can do to the gRPC edge of a real server on loopback, and what
// it answers: HTTP/2 frames cut short or garbled (the stream is reset, the connection closed);
// gRPC messages whose 5-byte prefix lies, is too large or claims compression
// that was never negotiated; wrong or missing content types; bytes that are not the method's
// protobuf; thousands of streams at once (refused beyond the per-role limit, threads back to
// the baseline after); deadlines that expire in the middle of an ingest stream (nothing acked is
// lost, nothing resent is stored twice) and of watch streams (their slots are freed). After
// every case the server must still ingest and answer reads.
#include <algorithm>
#include <atomic>
#include <fstream>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/calibration_request.h"
#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/raw_http2.h"
#include "tests/rpc/test_server.h"
#include "tests/util/gate.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/fleet.grpc.pb.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

using std::chrono::milliseconds;
using std::chrono::seconds;
using Clock = std::chrono::steady_clock;
using test::BatchOf;
using test::GrpcMessage;
using test::GrpcRequestHeaders;
using test::H2Call;
using test::H2Reply;
using test::Http2Frame;
using test::JigSamples;
using test::kGatewayToken;
using test::kOperatorToken;
using test::kViewerToken;
using test::RawExchange;
using test::RawIngest;
using test::RawReply;
using test::StartServer;
using test::TempDir;

constexpr char kListDevices[] = "/uwb.v1.Fleet/ListDevices";
constexpr char kStreamSamples[] = "/uwb.v1.Ingest/StreamSamples";

// The server's thread count (in-process: this test's own).
int Threads() {
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("Threads:", 0) == 0) return std::stoi(line.substr(8));
  }
  return -1;
}

std::string Settings() { return Http2Frame(test::kSettingsFrame, 0, 0, ""); }

std::string Preface() { return std::string(test::kHttp2Preface) + Settings(); }

class GrpcNegativeTest : public ::testing::Test {
 protected:
  void SetUp() override { Start(test::WithTestTokens()); }

  void Start(ServerConfig config) {
    server_.reset();
    server_ = StartServer(dir_, std::move(config));
    ASSERT_NE(server_, nullptr);
  }

  // The default test configuration where one token may take every slot of its role: the role's
  // limit is what the flood tests hit (one token floods).
  static ServerConfig OneClientMayTakeTheRole() {
    ServerConfig config = test::WithTestTokens();
    config.stream_limits.max_streams_per_client = 1 << 20;
    return config;
  }

  // The default test configuration with one gateway stream slot: a leak shows at once.
  static ServerConfig OneGatewayStream() {
    ServerConfig config = test::WithTestTokens();
    config.stream_limits.max_gateway_streams = 1;
    return config;
  }

  int port() const { return server_->port(); }
  std::string address() const { return absl::StrCat("127.0.0.1:", port()); }

  // A normal client still gets its samples stored and acknowledged, and a read answers what it
  // stored: the gateway is known with its last batch's time.
  void ExpectHealthy(const std::string& after) {
    SCOPED_TRACE("healthy after: " + after);
    // The broken calls gave their stream slots back (with OneGatewayStream(), a slot kept by
    // a broken call refuses every gateway from here on).
    grpc::Status slot;
    for (const auto end = Clock::now() + seconds(60); Clock::now() < end;) {
      RawIngest probe(port(), kGatewayToken);
      slot = probe.Finish();
      if (slot.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED) break;
      std::this_thread::sleep_for(milliseconds(20));
    }
    EXPECT_TRUE(slot.ok()) << slot.error_code() << " " << slot.error_message();
    const std::string gateway = absl::StrCat("healthy-", ++healthy_checks_);
    const int64_t before = *server_->store().samples().CountSamples();
    const client::IngestTotals totals =
        test::SendAll(address(), kGatewayToken, JigSamples(1, healthy_checks_), gateway);
    EXPECT_EQ(totals.accepted, 6);
    EXPECT_EQ(*server_->store().samples().CountSamples(), before + 6);
    auto fleet = v1::Fleet::NewStub(test::PlainChannel(port()));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + seconds(10));
    context.AddMetadata("authorization", absl::StrCat("Bearer ", kViewerToken));
    v1::GetGatewayRequest request;
    request.set_id(gateway);
    v1::Gateway got;
    const grpc::Status read = fleet->GetGateway(&context, request, &got);
    EXPECT_TRUE(read.ok()) << read.error_code() << " " << read.error_message();
    EXPECT_GT(got.last_seen_ns(), 0);
  }

  TempDir dir_{"grpc-negative"};
  std::unique_ptr<UwbServer> server_;
  int healthy_checks_ = 0;
};

// --- Frames cut short or garbled: the connection is closed, nothing else is hurt -------------

TEST_F(GrpcNegativeTest, TruncatedAndGarbledFramesCloseTheConnection) {
  Start(OneGatewayStream());
  const std::string headers =
      test::HpackBlock(GrpcRequestHeaders(port(), kStreamSamples, kGatewayToken));
  // The client half-closes after its bytes (it has nothing more to send): the server must then
  // close too, and end the stream it had opened with RST_STREAM. gRPC 1.51 answers a header
  // block it cannot decode on the stream, not with the connection-wide GOAWAY of RFC 9113.
  const struct {
    const char* what;
    std::string bytes;
    bool stream_reset;  // a stream was opened: the server resets it
  } cases[] = {
      {"garbage instead of the preface", "GET / HTTP/1.1\r\n\r\n\xff\xfe garbage", false},
      {"a HEADERS frame that announces 100 bytes and brings 10",
       Preface() +
           Http2Frame(test::kHeadersFrame, test::kEndHeaders, 1, headers.substr(0, 10), 100),
       true},
      {"a HEADERS frame whose block is not HPACK",
       Preface() + Http2Frame(test::kHeadersFrame, test::kEndHeaders, 1, std::string(12, '\xff')),
       true},
      {"a frame larger than SETTINGS_MAX_FRAME_SIZE",
       Preface() + Http2Frame(test::kHeadersFrame, test::kEndHeaders, 1, headers, 1 << 20), true},
      {"DATA on a stream that was never opened",
       Preface() + Http2Frame(test::kDataFrame, 0, 3, GrpcMessage("x")), false},
      {"an ingest stream whose DATA frame announces 50 bytes and brings 8",
       Preface() + Http2Frame(test::kHeadersFrame, test::kEndHeaders, 1, headers) +
           Http2Frame(test::kDataFrame, 0, 1, GrpcMessage("abc"), 50),
       true},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.what);
    const RawReply reply = RawExchange(port(), c.bytes, /*half_close=*/true, seconds(5));
    EXPECT_TRUE(reply.closed) << "the server kept a broken connection open for 5 s";
    const bool reset =
        std::count(reply.frame_types.begin(), reply.frame_types.end(), test::kRstStreamFrame) > 0;
    EXPECT_EQ(reset, c.stream_reset);
    std::printf("%s: closed %d, RST_STREAM %d, GOAWAY %s\n", c.what, reply.closed, reset,
                reply.goaway_code ? absl::StrCat(*reply.goaway_code).c_str() : "none");
    ExpectHealthy(c.what);
  }
  EXPECT_EQ(*server_->store().samples().CountSamples(), 6 * healthy_checks_)
      << "only the health checks stored samples";
}

// --- gRPC messages that lie about themselves ---------------------------------------------------

class GrpcNegativeHttp2Test : public GrpcNegativeTest {
 protected:
  void SetUp() override {
    if (!test::HaveNghttp2()) {
      GTEST_SKIP() << "built without libnghttp2 (Debian: libnghttp2-dev; deploy/install-deps.sh "
                      "installs it): the raw HTTP/2 request tests are skipped";
    }
    GrpcNegativeTest::SetUp();
  }

  H2Reply Call(const std::vector<std::pair<std::string, std::string>>& headers,
               const std::string& body) {
    return H2Call(port(), headers, body, /*end_stream=*/true, seconds(10));
  }
};

TEST_F(GrpcNegativeHttp2Test, AWellFormedRawRequestIsAnsweredOk) {
  // The harness itself: a correct request by hand gets the real answer.
  const H2Reply reply =
      Call(GrpcRequestHeaders(port(), kListDevices, kViewerToken), GrpcMessage(""));
  ASSERT_TRUE(reply.answered);
  EXPECT_EQ(reply.headers.at(":status"), "200");
  EXPECT_EQ(reply.GrpcStatus(), 0) << reply.GrpcMessageText();
}

TEST_F(GrpcNegativeHttp2Test, APrefixThatPromisesMoreThanTheStreamBringsIsNeverTaken) {
  // The stream ends 90 bytes short of the message its prefix announced. gRPC hands the method
  // no message: a unary call fails with INTERNAL; the ingest stream sees a stream without
  // batches and ends without an ack, so a gateway resends; nothing is stored either way.
  const H2Reply unary = Call(GrpcRequestHeaders(port(), kListDevices, kViewerToken),
                             GrpcMessage("0123456789", false, 100));
  ASSERT_TRUE(unary.answered) << "no answer within 10 s";
  std::printf("ListDevices, 10 of 100 bytes: grpc-status %d '%s'\n", unary.GrpcStatus(),
              unary.GrpcMessageText().c_str());
  EXPECT_EQ(unary.GrpcStatus(), static_cast<int>(grpc::StatusCode::INTERNAL));
  const H2Reply ingest =
      Call(GrpcRequestHeaders(port(), kStreamSamples, kGatewayToken),
           GrpcMessage(BatchOf("gw-cut", 1, JigSamples(1, 3)).SerializeAsString(), false, 4000));
  ASSERT_TRUE(ingest.answered) << "no answer within 10 s";
  std::printf("StreamSamples, a batch 4000 bytes short: grpc-status %d, %zu bytes of acks\n",
              ingest.GrpcStatus(), ingest.body.size());
  EXPECT_TRUE(ingest.body.empty()) << "a cut batch was acknowledged";
  EXPECT_EQ(*server_->store().samples().CountSamples(), 0);
  ExpectHealthy("a prefix that promises more");
}

TEST_F(GrpcNegativeHttp2Test, AMessageOverTheMaximumSizeIsResourceExhausted) {
  for (const char* path : {kListDevices, kStreamSamples}) {
    SCOPED_TRACE(path);
    const std::string token = path == std::string(kListDevices) ? kViewerToken : kGatewayToken;
    // 5 MiB sent in full (the server takes 4 MiB).
    const H2Reply full =
        Call(GrpcRequestHeaders(port(), path, token), GrpcMessage(std::string(5 << 20, 'x')));
    ASSERT_TRUE(full.answered) << "no answer within 10 s";
    std::printf("%s, 5 MiB: grpc-status %d '%s'\n", path, full.GrpcStatus(),
                full.GrpcMessageText().c_str());
    EXPECT_EQ(full.GrpcStatus(), static_cast<int>(grpc::StatusCode::RESOURCE_EXHAUSTED));
    EXPECT_NE(full.GrpcMessageText().find("larger than max"), std::string::npos);
    // 64 MiB announced and never sent, the stream left open: gRPC 1.51 sizes a message when it
    // is complete, so the call waits for the rest until its deadline (never longer), holding
    // only the bytes that came.
    std::vector<std::pair<std::string, std::string>> headers =
        GrpcRequestHeaders(port(), path, token);
    for (auto& [name, value] : headers) {
      if (name == "grpc-timeout") value = "500m";
    }
    const H2Reply announced = H2Call(port(), headers, GrpcMessage("0123456789", false, 64 << 20),
                                     /*end_stream=*/false, seconds(10));
    ASSERT_TRUE(announced.answered) << "no answer within 10 s of a 500 ms deadline";
    EXPECT_EQ(announced.GrpcStatus(), static_cast<int>(grpc::StatusCode::DEADLINE_EXCEEDED));
    ExpectHealthy(path);
  }
  // The same through a real client.
  std::string response;
  const grpc::Status status =
      test::GenericUnary(port(), kListDevices, kViewerToken, std::string(5 << 20, '\0'), &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
  ExpectHealthy("a 5 MiB request");
}

TEST_F(GrpcNegativeHttp2Test, ACompressedFlagWithoutAnEncodingStillParsesTheBytes) {
  // gRPC 1.51 reads a message flagged compressed on a call without grpc-encoding as identity
  // (the gRPC spec asks for INTERNAL): the bytes still go through the method's parser, so an
  // empty request is served and garbage is INVALID_ARGUMENT as without the flag.
  const H2Reply empty =
      Call(GrpcRequestHeaders(port(), kListDevices, kViewerToken), GrpcMessage("", true));
  ASSERT_TRUE(empty.answered);
  EXPECT_EQ(empty.GrpcStatus(), 0) << empty.GrpcMessageText();
  for (const auto& [path, token, names] :
       {std::tuple{kListDevices, kViewerToken, kListDevices},
        std::tuple{kStreamSamples, kGatewayToken, "message 1 of the stream"}}) {
    SCOPED_TRACE(path);
    const H2Reply reply =
        Call(GrpcRequestHeaders(port(), path, token), GrpcMessage("\xff\xff garbage", true));
    ASSERT_TRUE(reply.answered) << "no answer within 10 s";
    std::printf("%s, compressed flag, no grpc-encoding, garbage: grpc-status %d '%s'\n", path,
                reply.GrpcStatus(), reply.GrpcMessageText().c_str());
    EXPECT_EQ(reply.GrpcStatus(), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
    EXPECT_NE(reply.GrpcMessageText().find(names), std::string::npos);
    ExpectHealthy(path);
  }
}

TEST_F(GrpcNegativeHttp2Test, AWrongOrMissingContentTypeIsServedOnlyAsGrpc) {
  // gRPC 1.51 logs a content-type that is not application/grpc and serves the call as gRPC
  // anyway (no HTTP 415): what is checked is the body, as gRPC framing. A valid gRPC body is
  // answered. A JSON body's first bytes read as a bad frame, and gRPC hands the method an empty
  // message or none: the ingest stream acks nothing and stores nothing; a unary read
  // answers as for an empty request (the caller's token still decides what it may read).
  for (const char* content_type : {"application/json", ""}) {
    SCOPED_TRACE(content_type);
    for (const char* path : {kListDevices, kStreamSamples}) {
      SCOPED_TRACE(path);
      const std::string token = path == std::string(kListDevices) ? kViewerToken : kGatewayToken;
      std::vector<std::pair<std::string, std::string>> headers =
          GrpcRequestHeaders(port(), path, token);
      headers.erase(std::remove_if(headers.begin(), headers.end(),
                                   [](const auto& h) { return h.first == "content-type"; }),
                    headers.end());
      if (*content_type != '\0') headers.emplace_back("content-type", content_type);
      const H2Reply json = Call(headers, "{\"gateway_id\": \"gw-json\"}");
      ASSERT_TRUE(json.answered) << "no answer within 10 s";
      std::printf("content-type '%s', %s, a JSON body: grpc-status %d '%s'\n", content_type, path,
                  json.GrpcStatus(), json.GrpcMessageText().c_str());
      EXPECT_NE(json.GrpcStatus(), -1) << "no gRPC status";
      if (path == std::string(kStreamSamples)) {
        // The stream either has no message or an empty one (gRPC decides, by how the bytes
        // arrived): ended without an ack, or refused for its empty gateway_id.
        EXPECT_TRUE(json.body.empty()) << "a JSON body was acknowledged";
        if (json.GrpcStatus() != 0) {
          EXPECT_EQ(json.GrpcStatus(), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
          EXPECT_NE(json.GrpcMessageText().find("gateway_id ''"), std::string::npos)
              << "the JSON's gateway_id was read";
        }
      }
    }
    const H2Reply grpc_body = Call(
        [&] {
          auto h = GrpcRequestHeaders(port(), kListDevices, kViewerToken);
          for (auto& [name, value] : h) {
            if (name == "content-type") value = content_type;
          }
          return h;
        }(),
        GrpcMessage(""));
    ASSERT_TRUE(grpc_body.answered);
    EXPECT_EQ(grpc_body.headers.at(":status"), "200");
    EXPECT_EQ(grpc_body.GrpcStatus(), 0) << grpc_body.GrpcMessageText();
    ExpectHealthy(content_type);
  }
  EXPECT_EQ(*server_->store().samples().CountSamples(), 6 * healthy_checks_);
}

// --- Bytes that are not the method's protobuf -------------------------------------------------

TEST_F(GrpcNegativeTest, GarbageForStreamingAndUnaryMethodsIsInvalidArgument) {
  const std::string garbage = "\xff\xff\xff\xff not a protobuf";
  for (const auto& [method, token] :
       {std::pair{"/uwb.v1.Positioning/WatchPositions", kViewerToken},
        std::pair{"/uwb.v1.Calibration/WatchJob", kViewerToken},
        std::pair{"/uwb.v1.Calibration/StartCalibration", kOperatorToken},
        std::pair{"/uwb.v1.Fleet/GetGateway", kViewerToken}}) {
    SCOPED_TRACE(method);
    test::GenericCall call(port(), method, token);
    ASSERT_TRUE(call.Write(garbage));
    EXPECT_FALSE(call.Read().has_value());
    const grpc::Status status = call.Finish();
    std::printf("%s with garbage: %d '%s'\n", method, status.error_code(),
                status.error_message().c_str());
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
    EXPECT_NE(status.error_message().find(method), std::string::npos) << status.error_message();
  }
  std::string response;
  const grpc::Status unknown =
      test::GenericUnary(port(), "/uwb.v1.Fleet/NoSuchMethod", kViewerToken, "", &response);
  EXPECT_EQ(unknown.error_code(), grpc::StatusCode::UNIMPLEMENTED) << unknown.error_message();
  ExpectHealthy("garbage requests");
}

// --- Thousands of streams ---------------------------------------------------------------------

// `count` streams opened at once on a completion queue, spread over `channels` connections of
// their own; each ends when the server finishes it or the test cancels it.
class StreamFlood {
 public:
  // Starts call `k` with `context` on `cq`: StartCall with `start_tag`, Finish into `status`
  // with `finish_tag`. Returns the call object, kept until the flood is destroyed.
  using Open = std::function<std::shared_ptr<void>(
      const std::shared_ptr<grpc::Channel>& channel, grpc::ClientContext* context,
      grpc::CompletionQueue* cq, void* start_tag, grpc::Status* status, void* finish_tag)>;

  StreamFlood(const std::string& address, const std::string& token, int count, int channels,
              const Open& open) {
    for (int k = 0; k < channels; ++k) {
      grpc::ChannelArguments args;
      args.SetInt("uwb.test.channel", k);  // a connection of its own
      channels_.push_back(
          grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
    }
    for (int k = 0; k < count; ++k) {
      auto s = std::make_unique<Stream>();
      s->context.set_deadline(std::chrono::system_clock::now() + seconds(60));
      s->context.AddMetadata("authorization", absl::StrCat("Bearer ", token));
      s->call = open(channels_[static_cast<size_t>(k % channels)], &s->context, &cq_, &started_,
                     &s->status, s.get());
      streams_.push_back(std::move(s));
    }
  }

  ~StreamFlood() {
    CancelAll();
    WaitFinished(static_cast<int>(streams_.size()));
    cq_.Shutdown();
    void* tag = nullptr;
    bool ok = false;
    while (cq_.Next(&tag, &ok)) {
    }
  }

  // Takes completions until `want` streams have finished or 45 s have passed (a loaded
  // machine; ~2 s otherwise).
  void WaitFinished(int want) {
    const auto end = std::chrono::system_clock::now() + seconds(45);
    void* tag = nullptr;
    bool ok = false;
    while (finished_ < want && cq_.AsyncNext(&tag, &ok, end) == grpc::CompletionQueue::GOT_EVENT) {
      if (tag != &started_) {
        static_cast<Stream*>(tag)->finished = true;
        ++finished_;
      }
    }
  }

  void CancelAll() {
    for (const auto& s : streams_) s->context.TryCancel();
  }

  int finished() const { return finished_; }

  // The finished streams refused with RESOURCE_EXHAUSTED naming `flag`; the first other
  // answer goes to `other`.
  int Refused(const std::string& flag, std::string* other) const {
    int refused = 0;
    for (const auto& s : streams_) {
      if (!s->finished) continue;
      if (s->status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED &&
          s->status.error_message().find(flag) != std::string::npos) {
        ++refused;
      } else if (other->empty()) {
        *other = absl::StrCat(s->status.error_code(), " ", s->status.error_message());
      }
    }
    return refused;
  }

 private:
  struct Stream {
    grpc::ClientContext context;
    std::shared_ptr<void> call;
    grpc::Status status;
    bool finished = false;
  };
  std::vector<std::shared_ptr<grpc::Channel>> channels_;
  grpc::CompletionQueue cq_;
  int started_ = 0;  // the tag of every StartCall; a Finish's tag is its Stream
  int finished_ = 0;
  std::vector<std::unique_ptr<Stream>> streams_;
};

// Polls until the thread count is back within `slack` of `baseline` (at most 60 s: a bound
// against a hang, as thousands of threads end slowly under TSan on a loaded machine).
int ThreadsBackTo(int baseline, int slack) {
  int now = Threads();
  for (int k = 0; k < 600 && now > baseline + slack; ++k) {
    std::this_thread::sleep_for(milliseconds(100));
    now = Threads();
  }
  return now;
}

TEST_F(GrpcNegativeTest, FiveThousandIngestStreamsAreRefusedBeyondTheLimitAndAllEnd) {
  constexpr int kStreams = 5000;
  const int limit = edge::StreamLimitOptions().max_gateway_streams;  // the default, 256
  Start(OneClientMayTakeTheRole());
  ExpectHealthy("start");  // gRPC's own threads exist before the baseline is taken
  const int baseline = Threads();
  {
    StreamFlood flood(
        address(), kGatewayToken, kStreams, 4,
        [](const std::shared_ptr<grpc::Channel>& channel, grpc::ClientContext* context,
           grpc::CompletionQueue* cq, void* start, grpc::Status* status, void* finish) {
          auto stub = v1::Ingest::NewStub(channel);
          std::shared_ptr<grpc::ClientAsyncReaderWriter<v1::SampleBatch, v1::BatchAck>> call =
              stub->PrepareAsyncStreamSamples(context, cq);
          call->StartCall(start);
          call->Finish(status, finish);
          return std::shared_ptr<void>(call);
        });
    flood.WaitFinished(kStreams - limit);
    const int peak = Threads();
    std::string other;
    const int refused = flood.Refused("--max-streams-gateway", &other);
    std::printf(
        "%d ingest streams: %d refused with RESOURCE_EXHAUSTED, %d open; threads %d before, %d "
        "with them open\n",
        kStreams, refused, kStreams - flood.finished(), baseline, peak);
    EXPECT_EQ(refused, kStreams - limit);
    EXPECT_EQ(flood.finished(), kStreams - limit) << other;
    // Another role's streams have their own limit: an operator still ingests meanwhile.
    RawIngest by_operator(port(), kOperatorToken);
    EXPECT_TRUE(by_operator.Write(BatchOf("op-during", 1, JigSamples(1, 77))));
    EXPECT_TRUE(by_operator.Read().has_value());
    EXPECT_TRUE(by_operator.Finish().ok());

    flood.CancelAll();
    flood.WaitFinished(kStreams);
    EXPECT_EQ(flood.finished(), kStreams) << "streams still open after their cancel";
  }
  ExpectHealthy("5000 ingest streams");  // waits for the gateway slots to come back
  const int after = ThreadsBackTo(baseline, 8);
  std::printf("threads after they closed: %d\n", after);
  EXPECT_LE(after, baseline + 8);
}

// Every open position watch takes a server thread (the synchronous API), and so, briefly, does
// each refused one: the limit is what bounds the threads held, and they end with the watches.
TEST_F(GrpcNegativeTest, TwoThousandPositionWatchesAreRefusedBeyondTheLimitAndTheirThreadsEnd) {
  constexpr int kWatches = 2000;
  const int limit = edge::StreamLimitOptions().max_viewer_streams;  // the default, 256
  Start(OneClientMayTakeTheRole());
  ExpectHealthy("start");
  const int baseline = Threads();
  {
    StreamFlood flood(
        address(), kViewerToken, kWatches, 2,
        [](const std::shared_ptr<grpc::Channel>& channel, grpc::ClientContext* context,
           grpc::CompletionQueue* cq, void* start, grpc::Status* status, void* finish) {
          auto stub = v1::Positioning::NewStub(channel);
          std::shared_ptr<grpc::ClientAsyncReader<v1::TagPosition>> call =
              stub->PrepareAsyncWatchPositions(context, v1::WatchPositionsRequest(), cq);
          call->StartCall(start);
          call->Finish(status, finish);
          return std::shared_ptr<void>(call);
        });
    flood.WaitFinished(kWatches - limit);
    const int peak = Threads();
    std::string other;
    const int refused = flood.Refused("--max-streams-viewer", &other);
    std::printf("%d position watches: %d refused, %d open; threads %d before, %d with them open\n",
                kWatches, refused, kWatches - flood.finished(), baseline, peak);
    EXPECT_EQ(refused, kWatches - limit);
    EXPECT_EQ(flood.finished(), kWatches - limit) << other;
    flood.CancelAll();
    flood.WaitFinished(kWatches);
    EXPECT_EQ(flood.finished(), kWatches) << "watches still open after their cancel";
  }
  ExpectHealthy("2000 position watches");
  const int after = ThreadsBackTo(baseline, 8);
  std::printf("threads after they closed: %d\n", after);
  EXPECT_LE(after, baseline + 8);
}

// Issue 25, item 5: one gateway token held all 256 gateway slots with idle streams, and every
// other gateway was refused until the idle timeout. A client now holds at most its share; the
// role's other slots stay for the others, and a freed slot is the hoarder's again.
TEST_F(GrpcNegativeTest, OneGatewayTokenHoldsAtMostItsShareAndTheOthersStillIngest) {
  constexpr char kHoarder[] = "hoarder-token-0123456789";
  constexpr char kHonest[] = "honest-token-0123456789";
  ServerConfig config;
  config.auth = edge::Authorizer::FromTokens({{kHoarder, {edge::Role::kGateway, "gw-hoarder"}},
                                              {kHonest, {edge::Role::kGateway, "gw-honest"}},
                                              {kGatewayToken, {edge::Role::kGateway, "gw"}}});
  config.stream_limits.max_gateway_streams = 8;
  config.stream_limits.max_streams_per_client = 3;
  Start(config);
  const auto held_by = [&](const std::string& client) {
    return server_->stream_limits().open_by("gateway:" + client);
  };
  std::vector<std::unique_ptr<RawIngest>> hoard;
  for (int k = 0; k < 3; ++k) hoard.push_back(std::make_unique<RawIngest>(port(), kHoarder));
  for (const auto end = Clock::now() + seconds(60);
       held_by("gw-hoarder") < 3 && Clock::now() < end;) {
    std::this_thread::sleep_for(milliseconds(5));
  }
  ASSERT_EQ(held_by("gw-hoarder"), 3);
  // A fourth is refused at once, naming the flag; the role still has five free slots.
  RawIngest fourth(port(), kHoarder);
  const grpc::Status refused = fourth.Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("--max-streams-per-client"), std::string::npos)
      << refused.error_message();
  EXPECT_NE(refused.error_message().find("gw-hoarder"), std::string::npos);
  EXPECT_EQ(server_->stream_limits().open(edge::Role::kGateway), 3);
  // Another gateway ingests meanwhile, acknowledged and stored.
  RawIngest honest(port(), kHonest);
  ASSERT_TRUE(honest.Write(BatchOf("gw-honest", 1, JigSamples(1, 5))));
  const std::optional<v1::BatchAck> ack = honest.Read();
  ASSERT_TRUE(ack.has_value());
  EXPECT_EQ(ack->accepted(), 6u);
  EXPECT_TRUE(honest.Finish().ok());
  // One of the hoarder's streams ends: its slot is the hoarder's again.
  hoard.back()->Cancel();
  EXPECT_FALSE(hoard.back()->Finish().ok());
  hoard.pop_back();
  for (const auto end = Clock::now() + seconds(60);
       held_by("gw-hoarder") > 2 && Clock::now() < end;) {
    std::this_thread::sleep_for(milliseconds(5));
  }
  RawIngest again(port(), kHoarder);
  ASSERT_TRUE(again.Write(BatchOf("gw-hoarder", 1, JigSamples(1, 6))));
  EXPECT_TRUE(again.Read().has_value());
  EXPECT_TRUE(again.Finish().ok());
  for (auto& stream : hoard) stream->Cancel();
}

// Without tokens (--insecure-no-auth) a client is a peer address: every stream from loopback
// is one client's.
TEST_F(GrpcNegativeTest, WithoutTokensTheShareIsPerPeerAddress) {
  ServerConfig config;
  config.auth = edge::Authorizer::AllowAll();
  config.stream_limits.max_streams_per_client = 2;
  Start(config);
  std::vector<std::unique_ptr<RawIngest>> held;
  for (int k = 0; k < 2; ++k) held.push_back(std::make_unique<RawIngest>(port(), ""));
  for (const auto end = Clock::now() + seconds(60);
       server_->stream_limits().open_by("ipv4:127.0.0.1") < 2 && Clock::now() < end;) {
    std::this_thread::sleep_for(milliseconds(5));
  }
  ASSERT_EQ(server_->stream_limits().open_by("ipv4:127.0.0.1"), 2);
  RawIngest third(port(), "");
  const grpc::Status refused = third.Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("'ipv4:127.0.0.1'"), std::string::npos)
      << refused.error_message();
  for (auto& stream : held) stream->Cancel();
}

// --- Deadlines that expire mid-stream ---------------------------------------------------------

TEST_F(GrpcNegativeTest, AnIngestDeadlineMidStreamLosesNothingAckedAndStoresResendsOnce) {
  const std::vector<RangingSample> samples = JigSamples(10000, 5);  // 60000, seqs 1..60000
  constexpr size_t kBatch = 200;
  std::vector<v1::SampleBatch> batches;
  for (size_t at = 0; at < samples.size(); at += kBatch) {
    const std::vector<RangingSample> part(
        samples.begin() + static_cast<long>(at),
        samples.begin() + static_cast<long>(std::min(at + kBatch, samples.size())));
    batches.push_back(BatchOf("gw-deadline", batches.size() + 1, part));
  }

  auto stub = v1::Ingest::NewStub(test::PlainChannel(port()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + milliseconds(300));
  context.AddMetadata("authorization", absl::StrCat("Bearer ", kGatewayToken));
  auto stream = stub->StreamSamples(&context);
  std::vector<v1::BatchAck> acks;
  std::thread reader([&] {
    for (v1::BatchAck ack; stream->Read(&ack);) acks.push_back(ack);
  });
  size_t written = 0;
  // Paced so the 300 batches take over 600 ms: on a fast, quiet machine an unpaced stream is
  // all acked before the deadline, and nothing would be in flight when it expires.
  while (written < batches.size() && stream->Write(batches[written])) {
    ++written;
    std::this_thread::sleep_for(milliseconds(2));
  }
  stream->WritesDone();
  reader.join();
  const grpc::Status status = stream->Finish();
  ASSERT_TRUE(server_->store().Flush().ok());
  const int64_t stored = *server_->store().samples().CountSamples();
  int64_t acked_accepted = 0;
  for (const v1::BatchAck& ack : acks) acked_accepted += ack.accepted();
  std::printf(
      "deadline after 300 ms: %s; %zu of %zu batches written, %zu acked (%lld samples), "
      "%lld samples stored\n",
      status.error_message().c_str(), written, batches.size(), acks.size(),
      static_cast<long long>(acked_accepted), static_cast<long long>(stored));
  ASSERT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << status.error_message();
  ASSERT_LT(acks.size(), batches.size()) << "the deadline came after the last ack: no batch was "
                                            "in flight (make the stream longer)";
  EXPECT_GE(stored, acked_accepted);
  EXPECT_LE(stored, static_cast<int64_t>(written * kBatch));

  // Every acked batch is stored: sent again, each of its samples is a duplicate.
  {
    RawIngest again(port(), kGatewayToken);
    for (const v1::BatchAck& ack : acks) {
      ASSERT_TRUE(again.Write(batches[ack.batch_seq() - 1]));
      const std::optional<v1::BatchAck> second = again.Read();
      ASSERT_TRUE(second.has_value());
      EXPECT_EQ(second->accepted(), 0u) << "batch " << ack.batch_seq();
      EXPECT_EQ(second->duplicates(), ack.accepted()) << "batch " << ack.batch_seq();
    }
    EXPECT_TRUE(again.Finish().ok());
  }
  // A gateway resends everything unacked (here: everything): what the deadline cut off is
  // stored now, what was committed anyway is a duplicate, nothing is stored twice.
  const client::IngestTotals resent =
      test::SendAll(address(), kGatewayToken, samples, "gw-deadline", kBatch);
  EXPECT_EQ(resent.duplicates, stored);
  EXPECT_EQ(resent.accepted, static_cast<int64_t>(samples.size()) - stored);
  EXPECT_EQ(*server_->store().samples().CountSamples(), static_cast<int64_t>(samples.size()));
  ExpectHealthy("an ingest deadline");
}

TEST_F(GrpcNegativeTest, WatchesWithADeadlineEndWithDeadlineExceededAndFreeTheirSlot) {
  ServerConfig config = test::WithTestTokens();
  config.stream_limits.max_viewer_streams = 1;
  // The one calibration worker is held at this gate while it runs the first job, so the job
  // watched below waits in the queue until the test opens it: it cannot end before the watch's
  // deadline, however fast the machine.
  const auto gate = std::make_shared<test::Gate>();
  config.jobs.workers = 1;
  config.jobs.on_running = [gate](int64_t) { gate->Pass(); };
  test::OpenOnExit open_gate(*gate);
  Start(config);
  const auto viewer_streams = [&] { return server_->stream_limits().open(edge::Role::kViewer); };
  // Waits until no viewer stream holds the slot; the time that took. The bound only stops a
  // hang: a watch notices its deadline within the tracker's 200 ms wait.
  const auto slot_free_within = [&]() {
    const auto start = Clock::now();
    while (viewer_streams() > 0 && Clock::now() - start < seconds(60)) {
      std::this_thread::sleep_for(milliseconds(5));
    }
    EXPECT_EQ(viewer_streams(), 0) << "the slot was not freed within 60 s";
    return std::chrono::duration_cast<milliseconds>(Clock::now() - start);
  };

  // A position watch holds the slot (a second one is refused) until its deadline. The second is
  // sent once the server counts the first's slot; should the first's 800 ms pass before the
  // second arrives (a machine stalled that long), the pair is tried again.
  // The refusal is at once; the long deadline only keeps a slow connect from passing for it.
  const auto probe = [&] { return test::ProbeWatch(port(), kViewerToken, seconds(2)); };
  grpc::Status first, refused;
  milliseconds position_free{-1};
  for (int attempt = 0; attempt < 5; ++attempt) {
    std::atomic<bool> held_ended{false};
    std::thread holder([&] {
      first = test::ProbeWatch(port(), kViewerToken, milliseconds(800));
      held_ended = true;
    });
    while (viewer_streams() == 0 && !held_ended) std::this_thread::sleep_for(milliseconds(1));
    refused = probe();
    holder.join();
    position_free = slot_free_within();
    if (first.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED &&
        refused.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
      break;
    }
  }
  EXPECT_EQ(first.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << first.error_message();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("--max-streams-viewer"), std::string::npos);

  // A job watch on a job queued behind the held one.
  auto calibration = v1::Calibration::NewStub(test::PlainChannel(port()));
  const v1::StartCalibrationRequest start = *client::CalibrationRequestFromWords("paper", "jig:2");
  std::vector<int64_t> started;
  for (int k = 0; k < 2; ++k) {
    grpc::ClientContext context;
    context.AddMetadata("authorization", absl::StrCat("Bearer ", kOperatorToken));
    v1::CalibrationJob job;
    ASSERT_TRUE(calibration->StartCalibration(&context, start, &job).ok());
    started.push_back(job.job_id());
  }
  ASSERT_TRUE(gate->WaitArrived(1)) << "the worker never ran the first job";
  v1::CalibrationJob last_state;
  const auto watch_job = [&](milliseconds deadline, int* updates) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + deadline);
    context.AddMetadata("authorization", absl::StrCat("Bearer ", kViewerToken));
    v1::WatchJobRequest request;
    request.set_job_id(started.back());
    auto reader = calibration->WatchJob(&context, request);
    for (v1::CalibrationJob update; reader->Read(&update); ++*updates) last_state = update;
    return reader->Finish();
  };
  int updates = 0;
  const grpc::Status watched = watch_job(seconds(1), &updates);
  EXPECT_EQ(watched.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED)
      << watched.error_message() << "; the job: " << last_state.ShortDebugString();
  EXPECT_GE(updates, 1) << "the job's state comes first";
  EXPECT_EQ(last_state.status(), v1::JOB_STATUS_QUEUED) << last_state.ShortDebugString();
  const milliseconds job_free = slot_free_within();
  int again = 0;
  EXPECT_EQ(watch_job(milliseconds(500), &again).error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_GE(again, 1) << "the freed slot takes a new watch";
  std::printf(
      "viewer slot free again %lld ms after a position watch's deadline, %lld ms after a "
      "job watch's\n",
      static_cast<long long>(position_free.count()), static_cast<long long>(job_free.count()));
  ExpectHealthy("watch deadlines");
}

}  // namespace
}  // namespace uwb
