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
#include "grpc/health/v1/health.grpc.pb.h"
#include "gtest/gtest.h"
#include "server/wire/status.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"
#include "tests/util/gate.h"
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
using test::RawIngest;
using test::StartServer;
using test::TempDir;

// Sends one batch (6 samples of gateway "gw-raw") on a new ingest stream: the stream holds a
// slot once that is acked.
bool OpenedAndAcked(RawIngest& stream) {
  return stream.Write(BatchOf("gw-raw", 1, JigSamples(1, 1))) && stream.Read().has_value();
}

int ViewerStreams(const UwbServer& server) {
  return server.stream_limits().open(edge::Role::kViewer);
}

// Once no viewer stream holds a slot (the server frees one when it is done with the call, a
// moment after the client is), a new viewer watch is taken: the server counts it. `last` is how
// that watch ended (CANCELLED: it was taken, then cancelled). The bound only ends a hang.
bool WatchAccepted(const UwbServer& server, grpc::Status* last) {
  if (!test::PollUntil([&] { return ViewerStreams(server) == 0; })) {
    *last = grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "a viewer slot stayed held 60 s");
    return false;
  }
  *last =
      test::WatchUntilHeld(server.port(), kViewerToken, [&] { return ViewerStreams(server) == 1; });
  return last->error_code() == grpc::StatusCode::CANCELLED;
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
  // The slot is released when the server is done with the call, just after the client is; then
  // the next gateway stream is taken.
  EXPECT_TRUE(test::PollUntil([&] {
    return server->stream_limits().open(edge::Role::kGateway) == 0;
  })) << "the closed stream's slot was never released";
  RawIngest next(server->port(), kGatewayToken);
  EXPECT_TRUE(OpenedAndAcked(next));
  const grpc::Status last = next.Finish();
  EXPECT_TRUE(last.ok()) << last.error_message();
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
  context.set_wait_for_ready(true);
  auto first = stub->WatchPositions(&context, v1::WatchPositionsRequest());
  // The probe goes once the server holds the first: before that it would get the slot instead.
  ASSERT_TRUE(test::PollUntil([&] { return ViewerStreams(*server) == 1; }))
      << "the first watch was never taken";

  // Refused at once; should it be taken instead (the limit broken), it is cancelled.
  const grpc::Status refused = test::WatchUntilHeld(server->port(), kViewerToken,
                                                    [&] { return ViewerStreams(*server) == 2; });
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_NE(refused.error_message().find("--max-streams-viewer"), std::string::npos)
      << refused.error_message();

  context.TryCancel();
  EXPECT_EQ(first->Finish().error_code(), grpc::StatusCode::CANCELLED);
  grpc::Status last;
  EXPECT_TRUE(WatchAccepted(*server, &last)) << last.error_message();
}

// --- 6. Idle streams -------------------------------------------------------------------------

TEST(StreamLifecycleTest, AnIdleIngestStreamEndsWithUnavailable) {
  TempDir dir("lifecycle-idle");
  ServerConfig config;
  // Long enough that the server has surely read the first batch before the stream counts as idle
  // (its clock starts with the stream), however loaded the machine.
  config.ingest.idle_timeout = seconds(2);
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
  ASSERT_TRUE(server.WaitForLog("event=server.started", seconds(60))) << server.Log();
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
  ASSERT_TRUE(server.WaitForLog("--stream-idle-timeout-s", seconds(60))) << server.Log();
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
  // A peer answers a ping within a few milliseconds; the timeout leaves a loaded machine's
  // scheduler plenty of room, so only a peer that stopped answering is dropped.
  config.keepalive_time = seconds(1);
  config.keepalive_timeout = seconds(3);
  auto server = StartServer(dir, config);

  const std::string child_log = (dir.path() / "watch.log").string();
  auto child_output = [&] {
    std::stringstream text;
    text << std::ifstream(child_log).rdbuf();
    return text.str();
  };
  // The child's watch is the only viewer stream: the server counts it once it holds the slot.
  // (Should the child exit instead, e.g. its first connection failed, it is started again.)
  std::unique_ptr<WatchProcess> child;
  for (int k = 0; k < 5 && ViewerStreams(*server) == 0; ++k) {
    child = std::make_unique<WatchProcess>(server->port(), child_log);
    test::PollUntil([&] { return ViewerStreams(*server) == 1 || !child->Running(); });
  }
  ASSERT_EQ(ViewerStreams(*server), 1) << "the child's watch never held the slot\n"
                                       << child_output();
  // A peer that answers pings keeps its slot through several rounds of them (this wait only
  // lets pings happen; nothing here depends on how long they take)...
  std::this_thread::sleep_for(config.keepalive_time * 2 + config.keepalive_timeout);
  ASSERT_TRUE(child->Running()) << child_output();
  ASSERT_EQ(ViewerStreams(*server), 1) << "a peer that answers pings was dropped\n"
                                       << child_output();
  // ...and one that vanished without closing its connection loses it.
  child->Signal(SIGSTOP);
  EXPECT_TRUE(test::PollUntil([&] { return ViewerStreams(*server) == 0; }))
      << "the stopped peer still holds its slot";
  grpc::Status last;
  EXPECT_TRUE(WatchAccepted(*server, &last)) << last.error_message();
}

// --- 9. Shutdown -----------------------------------------------------------------------------

std::unique_ptr<UwbServer> StartOn(const TempDir& dir, int port, ServerConfig config = {}) {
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
  options.max_reconnects = 600;  // 2 min of retries: the restart below may be slow (TSan)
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

// Whether the server has stopped taking calls (a health check on a channel connected before
// fails): a shutting-down UwbServer stops only after every ingest stream was told to end.
bool StoppedTakingCalls(const std::shared_ptr<grpc::Channel>& connected) {
  auto stub = grpc::health::v1::Health::NewStub(connected);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + test::kCallDeadline);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status s = stub->Check(&context, {}, &response);
  return !s.ok() || response.status() != grpc::health::v1::HealthCheckResponse::SERVING;
}

TEST(StreamLifecycleTest, BatchesInFlightAtShutdownAreAckedOrResentExactlyOnce) {
  TempDir dir("lifecycle-shutdown-busy");
  const int port = test::FreeLoopbackPort();
  // A small window: while the store's writer is held below, the server reads a few batches of
  // the stream and leaves the rest with the gateway.
  ServerConfig config;
  config.ingest.max_in_flight_samples = 1000;
  auto server = StartOn(dir, port, config);
  ASSERT_NE(server, nullptr);
  client::Connection connection;
  connection.server = absl::StrCat("127.0.0.1:", port);
  client::GatewayOptions options;
  options.gateway_id = "gw-1";
  options.batch_size = 100;
  options.max_reconnects = 600;  // 2 min of retries: the restart below may be slow (TSan)
  options.initial_backoff = milliseconds(20);
  options.max_backoff = milliseconds(200);
  client::GatewayStream gateway(connection, options);
  const std::vector<RangingSample> samples = JigSamples(5000, 3);  // 30000 = 300 batches
  constexpr size_t kBeforeHold = 2000;                             // 20 batches
  std::atomic<bool> go_on{false};
  std::thread writer([&] {
    for (size_t k = 0; k < samples.size(); ++k) {
      if (k == kBeforeHold) test::PollUntil([&] { return go_on.load(); });
      if (!gateway.Add(samples[k]).ok()) return;
    }
  });
  struct JoinOnExit {
    std::thread& thread;
    std::atomic<bool>& go_on;
    ~JoinOnExit() {
      go_on = true;
      if (thread.joinable()) thread.join();
    }
  } join_writer{writer, go_on};
  // Connected first (waiting for it), so that a failed check below can only mean the shutdown.
  const std::shared_ptr<grpc::Channel> health = test::PlainChannel(port);
  ASSERT_TRUE(health->WaitForConnected(std::chrono::system_clock::now() + test::kCallDeadline));
  ASSERT_FALSE(StoppedTakingCalls(health));
  EXPECT_TRUE(test::PollUntil([&] { return gateway.totals().batches_acked > 0; }));

  // The store's writer is held inside a batch's completion (after its commit): nothing more is
  // committed, so nothing more is acknowledged, until the shutdown has told the stream to end.
  // Opened when the test ends, however it ends, so the store never closes under a held writer.
  const auto held = std::make_shared<test::Gate>();
  test::OpenOnExit release_writer(*held);
  std::atomic<int64_t> held_batch_inserted{-1};
  std::vector<RangingSample> hold = JigSamples(1, 99);  // 6 samples of another gateway
  for (RangingSample& sample : hold) sample.gateway.clear();
  const absl::Status submitted =
      server->store().Submit({"gw-hold", std::move(hold)},
                             [held, &held_batch_inserted](absl::StatusOr<storage::IngestResult> r) {
                               held_batch_inserted = r.ok() ? r->inserted : -1;
                               held->Pass();
                             });
  ASSERT_TRUE(submitted.ok()) << submitted;
  ASSERT_TRUE(held->WaitArrived(1)) << "the store's writer never came to the held batch";
  go_on = true;
  // Batches the server has read and handed to the store, waiting for their commit: in flight.
  EXPECT_TRUE(test::PollUntil([&] { return server->store().stats().queue_batches > 0; }));
  EXPECT_LT(gateway.totals().samples_acked, static_cast<int64_t>(samples.size()));

  const auto deadline = std::chrono::system_clock::now() + seconds(10);
  std::future<void> shut_down = std::async(std::launch::async, [&] { server->Shutdown(deadline); });
  // Once the stream was told to end it reads no more: then the writer may go on, the batches
  // in flight are committed and acknowledged, and the rest stays with the gateway.
  EXPECT_TRUE(test::PollUntil([&] { return StoppedTakingCalls(health); }));
  held->Open();
  EXPECT_EQ(shut_down.wait_until(deadline), std::future_status::ready)
      << "the shutdown did not return by its deadline";
  shut_down.wait();  // the server must not be destroyed under it
  const client::IngestTotals at_shutdown = gateway.totals();
  EXPECT_LT(at_shutdown.samples_acked, static_cast<int64_t>(samples.size()));
  server.reset();
  server = StartOn(dir, port, config);
  ASSERT_NE(server, nullptr);
  writer.join();
  const absl::Status flushed = gateway.Flush();
  EXPECT_TRUE(flushed.ok()) << flushed;
  const client::IngestTotals totals = gateway.totals();
  EXPECT_GE(totals.reconnects, 1) << "the shutdown came after the last batch: nothing shown";
  EXPECT_EQ(totals.samples_acked, 30000);
  EXPECT_EQ(totals.accepted + totals.duplicates, 30000);
  EXPECT_EQ(totals.rejected, 0);
  EXPECT_EQ(held_batch_inserted.load(), 6);
  EXPECT_EQ(*server->store().samples().CountSamples(), 30000 + 6) << "each sample stored once";
}

}  // namespace
}  // namespace uwb
