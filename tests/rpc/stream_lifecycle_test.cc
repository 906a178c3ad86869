// How long-lived calls start and end on a real server: the per-role stream limits refuse the
// stream beyond the cap until one closes, idle ingest streams are closed (and GatewayStream
// reconnects without a word), HTTP/2 keepalive frees the slot of a peer that stopped answering,
// and a shutdown ends streams promptly without losing a batch.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <fstream>
#include <future>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "server/wire/status.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

using std::chrono::milliseconds;
using std::chrono::seconds;
using Clock = std::chrono::steady_clock;
using test::BatchOf;
using test::JigSamples;
using test::kGatewayToken;
using test::kOperatorToken;
using test::kViewerToken;
using test::ProbeWatch;
using test::RawIngest;
using test::StartServer;
using test::TempDir;

// Sends one batch (6 samples of gateway "gw-raw") on a new ingest stream: the stream holds a
// slot once that is acked.
bool OpenedAndAcked(RawIngest& stream) {
  return stream.Write(BatchOf("gw-raw", 1, JigSamples(1, 1))) && stream.Read().has_value();
}

// Polls (until `within` has passed) for a watch the server accepts and holds for `hold`.
bool WatchAcceptedWithin(int port, Clock::duration within, grpc::Status* last) {
  const auto end = Clock::now() + within;
  do {
    *last = ProbeWatch(port, kViewerToken, milliseconds(1000));
    if (last->error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) return true;
    std::this_thread::sleep_for(milliseconds(200));
  } while (Clock::now() < end);
  return false;
}

// --- 5. Stream limits ------------------------------------------------------------------------

TEST(StreamLifecycleTest, GatewayStreamsBeyondTheLimitAreRefusedUntilOneCloses) {
  TempDir dir("lifecycle-gateway-limit");
  ServerConfig config = test::WithTestTokens();
  config.stream_limits.max_gateway_streams = 1;
  auto server = StartServer(dir, config);

  RawIngest first(server->port(), kGatewayToken);
  ASSERT_TRUE(OpenedAndAcked(first));
  RawIngest second(server->port(), kGatewayToken);
  EXPECT_FALSE(OpenedAndAcked(second));
  const grpc::Status refused = second.Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("--max-streams-gateway"), std::string::npos)
      << refused.error_message();
  // Another role's limit is its own.
  RawIngest by_operator(server->port(), kOperatorToken);
  EXPECT_TRUE(OpenedAndAcked(by_operator));
  EXPECT_TRUE(by_operator.Finish().ok());

  EXPECT_TRUE(first.Finish().ok());
  // The slot is released when the server is done with the call, just after the client is.
  bool accepted = false;
  grpc::Status last;
  for (int k = 0; k < 200 && !accepted; ++k) {
    RawIngest next(server->port(), kGatewayToken);
    accepted = OpenedAndAcked(next);
    last = next.Finish();
    if (!accepted) std::this_thread::sleep_for(milliseconds(50));
  }
  EXPECT_TRUE(accepted) << last.error_message();
}

TEST(StreamLifecycleTest, ViewerWatchesBeyondTheLimitAreRefusedUntilOneCloses) {
  TempDir dir("lifecycle-viewer-limit");
  ServerConfig config = test::WithTestTokens();
  config.stream_limits.max_viewer_streams = 1;
  auto server = StartServer(dir, config);

  auto stub = v1::Positioning::NewStub(test::PlainChannel(server->port()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + test::kCallDeadline);
  context.AddMetadata("authorization", absl::StrCat("Bearer ", kViewerToken));
  auto first = stub->WatchPositions(&context, v1::WatchPositionsRequest());
  // Time for the server to take it: a probe before that would get the slot instead.
  std::this_thread::sleep_for(milliseconds(500));

  // The first watch sends nothing back; probes find out when it holds the slot.
  const grpc::Status refused = test::ProbeWatchUntil(
      server->port(), kViewerToken, grpc::StatusCode::RESOURCE_EXHAUSTED, 20, milliseconds(100));
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("--max-streams-viewer"), std::string::npos)
      << refused.error_message();

  context.TryCancel();
  EXPECT_EQ(first->Finish().error_code(), grpc::StatusCode::CANCELLED);
  grpc::Status last;
  EXPECT_TRUE(WatchAcceptedWithin(server->port(), seconds(20), &last)) << last.error_message();
}

// --- 6. Idle streams -------------------------------------------------------------------------

TEST(StreamLifecycleTest, AnIdleIngestStreamEndsWithUnavailable) {
  TempDir dir("lifecycle-idle");
  ServerConfig config;
  config.ingest.idle_timeout = milliseconds(300);
  auto server = StartServer(dir, config);
  for (const bool sends_a_batch : {false, true}) {
    RawIngest stream(server->port(), "");
    if (sends_a_batch) {
      ASSERT_TRUE(OpenedAndAcked(stream));
    }
    // No half-close: a silent gateway; the call's own deadline bounds this read.
    EXPECT_FALSE(stream.Read().has_value());
    const grpc::Status status = stream.Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << status.error_message();
    EXPECT_NE(status.error_message().find("idle"), std::string::npos) << status.error_message();
    EXPECT_NE(status.error_message().find("--stream-idle-timeout-s"), std::string::npos)
        << status.error_message();
    // The trailer tells a gateway that what it wrote meanwhile was never read (resend, no error).
    const auto end = stream.Trailers().find(wire::kStreamEndKey);
    ASSERT_NE(end, stream.Trailers().end());
    EXPECT_EQ(end->second, wire::kStreamEndIdle);
  }
}

// An ingest service scripted to close its first stream as idle just as the second batch
// arrives, as a real server does when the gateway writes a batch the moment the idle timer
// fires: the batch is read but never acknowledged. Later streams acknowledge every batch.
class ClosesIdleOnTheSecondBatch final : public v1::Ingest::Service {
 public:
  grpc::Status StreamSamples(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::BatchAck, v1::SampleBatch>* stream) override {
    const int call = ++streams;
    v1::SampleBatch batch;
    for (int read = 1; stream->Read(&batch); ++read) {
      if (call == 1 && read == 2) {
        context->AddTrailingMetadata(wire::kStreamEndKey, wire::kStreamEndIdle);
        return grpc::Status(grpc::StatusCode::UNAVAILABLE, "no batch for 1 s: idle");
      }
      v1::BatchAck ack;
      ack.set_batch_seq(batch.batch_seq());
      ack.set_accepted(static_cast<uint32_t>(batch.samples_size()));
      stream->Write(ack);
    }
    return grpc::Status::OK;
  }
  std::atomic<int> streams{0};
};

TEST(StreamLifecycleTest, ABatchWrittenAsTheServerClosesIdleIsResentWithoutAFailure) {
  ClosesIdleOnTheSecondBatch service;
  int port = 0;
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  ASSERT_NE(port, 0);
  client::Connection connection;
  connection.server = absl::StrCat("127.0.0.1:", port);
  client::GatewayOptions options;
  options.gateway_id = "gw-1";
  options.batch_size = 20;
  std::atomic<int> retries{0};
  options.on_retry = [&](const client::RetryEvent&) { ++retries; };
  client::GatewayStream stream(connection, options);
  const std::vector<RangingSample> samples = JigSamples(20, 1);
  for (size_t k = 0; k < 20; ++k) ASSERT_TRUE(stream.Add(samples[k]).ok());
  ASSERT_TRUE(stream.Flush().ok());  // batch 1 acknowledged
  for (size_t k = 20; k < 40; ++k) ASSERT_TRUE(stream.Add(samples[k]).ok());
  const absl::Status closed = stream.Close();
  EXPECT_TRUE(closed.ok()) << closed;
  EXPECT_EQ(stream.totals().batches_acked, 2);
  EXPECT_EQ(stream.totals().accepted, 40);
  EXPECT_EQ(service.streams.load(), 2);  // batch 2 went again, on a new stream
  EXPECT_EQ(stream.totals().reconnects, 0);
  EXPECT_EQ(retries.load(), 0) << "an idle close is not a failure to report";
  server->Shutdown();
}

// The binary, for its log: it shows that the stream really was closed between the bursts.
TEST(StreamLifecycleTest, AGatewayStreamIdleBetweenBurstsDeliversBothWithoutAnError) {
  TempDir dir("lifecycle-idle-bursts");
  const std::string listen = absl::StrCat("127.0.0.1:", test::FreeLoopbackPort());
  test::ServerProcess server({"--listen", listen, "--db", (dir.path() / "uwb.db").string(),
                              "--insecure-no-auth", "--stream-idle-timeout-s", "1"},
                             dir.path() / "server.log");
  ASSERT_TRUE(server.WaitForLog("event=server.started", seconds(20))) << server.Log();
  client::Connection connection;
  connection.server = listen;
  client::GatewayOptions options;
  options.gateway_id = "gw-1";
  options.batch_size = 50;
  options.max_reconnects = 3;
  std::atomic<int> retries{0};
  options.on_retry = [&](const client::RetryEvent&) { ++retries; };
  client::GatewayStream stream(connection, options);

  for (const RangingSample& s : JigSamples(20, 1)) ASSERT_TRUE(stream.Add(s).ok());
  ASSERT_TRUE(stream.Flush().ok());
  ASSERT_TRUE(server.WaitForLog("--stream-idle-timeout-s", seconds(20))) << server.Log();
  for (const RangingSample& s : JigSamples(20, 2)) ASSERT_TRUE(stream.Add(s).ok());
  const absl::Status closed = stream.Close();
  EXPECT_TRUE(closed.ok()) << closed;
  EXPECT_EQ(stream.totals().accepted, 240);
  EXPECT_EQ(stream.totals().reconnects, 0);
  EXPECT_EQ(retries.load(), 0) << "an idle close is not a failure to report";
}

// --- 7. Keepalive frees a dead peer's stream -------------------------------------------------

// `uwbctl positions watch` as a child process, SIGKILLed and reaped by the destructor.
class WatchProcess {
 public:
  WatchProcess(int port, const std::string& log) {
    const std::string server = absl::StrCat("127.0.0.1:", port);
    pid_ = fork();
    if (pid_ == 0) {
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
      if (fd >= 0) {
        dup2(fd, STDOUT_FILENO);
        dup2(fd, STDERR_FILENO);
      }
      execl(UWBCTL_BINARY, "uwbctl", "--server", server.c_str(), "--token", kViewerToken,
            "positions", "watch", static_cast<char*>(nullptr));
      _exit(127);
    }
  }
  ~WatchProcess() {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  bool Running() { return waitpid(pid_, nullptr, WNOHANG) == 0; }
  void Signal(int signal) { kill(pid_, signal); }

 private:
  pid_t pid_ = -1;
};

TEST(StreamLifecycleTest, KeepaliveFreesTheSlotOfAPeerThatStoppedAnswering) {
  TempDir dir("lifecycle-keepalive");
  ServerConfig config = test::WithTestTokens();
  config.stream_limits.max_viewer_streams = 1;
  config.keepalive_time = seconds(1);
  config.keepalive_timeout = seconds(1);
  auto server = StartServer(dir, config);

  const std::string child_log = (dir.path() / "watch.log").string();
  auto child_output = [&] {
    std::stringstream text;
    text << std::ifstream(child_log).rdbuf();
    return text.str();
  };
  // Wait until the child's watch holds the only slot. A probe sent before the child connected
  // would take the slot (and hold it a little after its own deadline), making the child exit
  // refused: so probe only after giving the child time, and start it again if it was refused.
  std::unique_ptr<WatchProcess> child;
  bool held = false;
  for (int k = 1; k <= 10 && !held; ++k) {
    if (child == nullptr || !child->Running()) {
      child = std::make_unique<WatchProcess>(server->port(), child_log);
    }
    std::this_thread::sleep_for(milliseconds(500) * k);
    held = child->Running() &&
           ProbeWatch(server->port(), kViewerToken, milliseconds(100)).error_code() ==
               grpc::StatusCode::RESOURCE_EXHAUSTED;
  }
  ASSERT_TRUE(held) << "the child's watch never held the slot";
  // A peer that answered pings for a while, then vanished without closing its connection.
  std::this_thread::sleep_for(seconds(3));
  ASSERT_EQ(ProbeWatch(server->port(), kViewerToken, milliseconds(100)).error_code(),
            grpc::StatusCode::RESOURCE_EXHAUSTED)
      << "running: " << child->Running() << "\n"
      << child_output();
  child->Signal(SIGSTOP);
  grpc::Status last;
  EXPECT_TRUE(WatchAcceptedWithin(server->port(), seconds(30), &last))
      << "the stopped peer still holds its slot: " << last.error_message();
}

// --- 9. Shutdown -----------------------------------------------------------------------------

std::unique_ptr<UwbServer> StartOn(const TempDir& dir, int port) {
  ServerConfig config;
  config.listen = absl::StrCat("127.0.0.1:", port);
  return StartServer(dir, config);
}

// Shutdown in another thread; whether it returned by its own deadline.
bool ShutdownReturnsByItsDeadline(UwbServer& server) {
  const auto deadline = std::chrono::system_clock::now() + seconds(10);
  std::future<void> done = std::async(std::launch::async, [&] { server.Shutdown(deadline); });
  const bool returned = done.wait_until(deadline) == std::future_status::ready;
  done.wait();  // the server must not be destroyed under it
  return returned;
}

TEST(StreamLifecycleTest, ShutdownEndsIdleStreamsPromptlyAndLosesNothing) {
  TempDir dir("lifecycle-shutdown");
  const int port = test::FreeLoopbackPort();
  auto server = StartOn(dir, port);
  ASSERT_NE(server, nullptr);
  client::Connection connection;
  connection.server = absl::StrCat("127.0.0.1:", port);
  client::GatewayOptions options;
  options.gateway_id = "gw-1";
  options.batch_size = 60;
  options.max_reconnects = 100;
  options.initial_backoff = milliseconds(20);
  options.max_backoff = milliseconds(200);
  client::GatewayStream gateway(connection, options);
  for (const RangingSample& s : JigSamples(30, 1)) ASSERT_TRUE(gateway.Add(s).ok());
  ASSERT_TRUE(gateway.Flush().ok());  // connected, now idle
  RawIngest raw(port, "");
  ASSERT_TRUE(OpenedAndAcked(raw));

  EXPECT_TRUE(ShutdownReturnsByItsDeadline(*server)) << "an idle stream held the server";
  EXPECT_FALSE(raw.Read().has_value());
  const grpc::Status ended = raw.Finish();
  EXPECT_EQ(ended.error_code(), grpc::StatusCode::UNAVAILABLE) << ended.error_message();
  EXPECT_NE(ended.error_message().find("shutting down"), std::string::npos)
      << ended.error_message();

  // Batches added while the server is down are resent once it is back.
  for (const RangingSample& s : JigSamples(30, 2)) ASSERT_TRUE(gateway.Add(s).ok());
  server.reset();
  server = StartOn(dir, port);
  ASSERT_NE(server, nullptr);
  const absl::Status flushed = gateway.Flush();
  EXPECT_TRUE(flushed.ok()) << flushed;
  EXPECT_EQ(*server->store().samples().CountSamples(), 360 + 6);  // + the raw stream's batch
}

TEST(StreamLifecycleTest, BatchesInFlightAtShutdownAreAckedOrResentExactlyOnce) {
  TempDir dir("lifecycle-shutdown-busy");
  const int port = test::FreeLoopbackPort();
  auto server = StartOn(dir, port);
  ASSERT_NE(server, nullptr);
  client::Connection connection;
  connection.server = absl::StrCat("127.0.0.1:", port);
  client::GatewayOptions options;
  options.gateway_id = "gw-1";
  options.batch_size = 100;
  options.max_reconnects = 100;
  options.initial_backoff = milliseconds(20);
  options.max_backoff = milliseconds(200);
  client::GatewayStream gateway(connection, options);
  const std::vector<RangingSample> samples = JigSamples(5000, 3);  // 30000 = 300 batches
  std::thread writer([&] {
    for (const RangingSample& s : samples) {
      if (!gateway.Add(s).ok()) return;
    }
  });
  const auto until = Clock::now() + seconds(30);
  while (gateway.totals().batches_acked == 0 && Clock::now() < until) {
    std::this_thread::sleep_for(milliseconds(5));
  }
  EXPECT_GT(gateway.totals().batches_acked, 0);
  EXPECT_TRUE(ShutdownReturnsByItsDeadline(*server));
  server.reset();
  server = StartOn(dir, port);
  ASSERT_NE(server, nullptr);
  writer.join();
  const absl::Status flushed = gateway.Flush();
  EXPECT_TRUE(flushed.ok()) << flushed;
  const client::IngestTotals totals = gateway.totals();
  EXPECT_GE(totals.reconnects, 1) << "the shutdown came after the last batch: nothing shown";
  EXPECT_EQ(totals.samples_acked, 30000);
  EXPECT_EQ(totals.accepted + totals.duplicates, 30000);
  EXPECT_EQ(totals.rejected, 0);
  EXPECT_EQ(*server->store().samples().CountSamples(), 30000) << "each sample stored once";
}

}  // namespace
}  // namespace uwb
