// What a gateway sees when the database stops taking writes (a full disk, simulated with the
// store's size limit, which fails exactly as SQLite does on a full disk): the stream ends at
// once with UNAVAILABLE and the reason, the client reports every retry, health says
// NOT_SERVING, and everything recovers by itself once there is room again.
#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/create_channel.h"
#include "gtest/gtest.h"
#include "server/wire/sample_convert.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/ingest.grpc.pb.h"

namespace uwb {
namespace {

using test::ConnectionTo;
using test::kGatewayToken;
using test::StartServer;
using test::TempDir;

constexpr int64_t kSmallDb = 512 * 1024;  // room for the schema and a few thousand samples

std::vector<RangingSample> ManySamples(int per_pair, uint64_t seed) {
  sim::JigParams jig;
  jig.devices = 6;
  jig.samples_per_pair = per_pair;
  return sim::SimulateJig(jig, {}, {}, seed).samples;
}

ServerConfig SmallDatabase() {
  ServerConfig config;
  config.store.max_size_bytes = kSmallDb;
  config.health_interval = std::chrono::milliseconds(50);
  return config;
}

std::string HealthOf(const UwbServer& server) {
  auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", server.port()),
                                     grpc::InsecureChannelCredentials());
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  // A fresh channel: on a loaded machine its first connection attempt may fail before the call
  // is sent; wait for it (the deadline only ends a hang).
  context.set_wait_for_ready(true);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) return status.error_message();
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
}

// Polls (every 50 ms, for at most `within`) until the server's health is `want`; returns the
// last answer. The default bound only ends a hang.
std::string WaitForHealth(const UwbServer& server, const std::string& want,
                          std::chrono::milliseconds within = std::chrono::seconds(60)) {
  const auto until = std::chrono::steady_clock::now() + within;
  std::string health = HealthOf(server);
  while (health != want && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    health = HealthOf(server);
  }
  return health;
}

TEST(IngestFailureTest, AFailedCommitEndsTheStreamAtOnceWithTheDatabaseReason) {
  TempDir dir("ingest-full");
  auto server = StartServer(dir, SmallDatabase());
  auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", server->port()),
                                     grpc::InsecureChannelCredentials());
  auto stub = v1::Ingest::NewStub(channel);
  grpc::ClientContext context;
  // Bounded: before the fix the server stopped acking and waited for the half-close forever.
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  auto stream = stub->StreamSamples(&context);
  const std::vector<RangingSample> samples = ManySamples(2000, 1);  // far more than fits
  // The rest is written once the first batch is acknowledged: otherwise the store may take the
  // first batches into one group commit with the others, too large to fit, and nothing fits.
  std::atomic<bool> first_acked{false}, ended{false};
  std::thread writer([&] {
    v1::SampleBatch batch;
    batch.set_gateway_id("gw-1");
    for (size_t k = 0; k < samples.size(); ++k) {
      wire::SampleToProto(samples[k], batch.add_samples());
      if (batch.samples_size() == 500 || k + 1 == samples.size()) {
        batch.set_batch_seq(batch.batch_seq() + 1);
        if (!stream->Write(batch)) return;  // the server ended the stream
        batch.clear_samples();
        while (!first_acked && !ended) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    }
    // Deliberately no WritesDone: a gateway with unacked batches keeps its stream open.
  });
  v1::BatchAck ack;
  int64_t acked = 0;
  while (stream->Read(&ack)) {
    acked += ack.accepted();
    first_acked = true;
  }
  ended = true;
  const grpc::Status status = stream->Finish();
  writer.join();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << status.error_message();
  EXPECT_NE(status.error_message().find("was not committed"), std::string::npos)
      << status.error_message();
  EXPECT_NE(status.error_message().find("full"), std::string::npos) << status.error_message();
  EXPECT_GT(acked, 0) << "what fitted is acknowledged before the stream ends";
  EXPECT_LT(acked, static_cast<int64_t>(samples.size()));
  // Nothing acknowledged is missing. Batches already queued behind the failed one may still
  // commit (a smaller transaction can fit): stored, never acknowledged, deduped when resent.
  absl::StatusOr<int64_t> stored = server->store().samples().CountSamples();
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_GE(*stored, acked);
}

TEST(IngestFailureTest, TheClientReportsEachRetryAndGivesUpWithTheReason) {
  TempDir dir("ingest-full-client");
  auto server = StartServer(dir, SmallDatabase());
  std::vector<client::RetryEvent> retries;
  client::GatewayOptions options;
  options.gateway_id = "gw-1";
  options.max_reconnects = 2;
  options.initial_backoff = std::chrono::milliseconds(10);
  options.on_retry = [&](const client::RetryEvent& e) { retries.push_back(e); };
  client::GatewayStream stream(ConnectionTo(*server, kGatewayToken), options);
  for (const RangingSample& s : ManySamples(2000, 2)) {
    if (!stream.Add(s).ok()) break;
  }
  const absl::Status closed = stream.Close();
  EXPECT_EQ(closed.code(), absl::StatusCode::kUnavailable) << closed;
  EXPECT_NE(closed.message().find("gave up"), std::string::npos) << closed;
  EXPECT_NE(closed.message().find("full"), std::string::npos) << closed;
  // Retries that made progress (part of the backlog still fitted) start the count afresh; the
  // last two in a row failed without progress, then the client gave up.
  ASSERT_GE(retries.size(), 2u);
  for (const client::RetryEvent& e : retries) {
    EXPECT_EQ(e.status.code(), absl::StatusCode::kUnavailable);
    EXPECT_NE(e.status.message().find("full"), std::string::npos) << e.status;
    EXPECT_GT(e.unacked_batches, 0u);
    EXPECT_NE(client::DescribeRetry("gw-1", e).find("retry"), std::string::npos);
  }
  EXPECT_EQ(retries[retries.size() - 2].attempt, 1);
  EXPECT_EQ(retries.back().attempt, 2);
}

TEST(IngestFailureTest, HealthIsNotServingWhileWritesFailAndRecoversByItself) {
  TempDir dir("ingest-health");
  ServerConfig config;
  config.health_interval = std::chrono::milliseconds(50);
  auto server = StartServer(dir, config);
  EXPECT_EQ(HealthOf(*server), "SERVING");
  const std::vector<RangingSample> samples = ManySamples(200, 3);
  auto send = [&](int max_reconnects) {
    client::GatewayOptions options;
    options.gateway_id = "gw-1";
    options.max_reconnects = max_reconnects;
    client::GatewayStream stream(ConnectionTo(*server, kGatewayToken), options);
    for (const RangingSample& s : samples) {
      if (!stream.Add(s).ok()) break;
    }
    return stream.Close();
  };
  // The disk is full: not a page more (a limit below the file's size stops its growth).
  ASSERT_TRUE(server->store().SetMaxSizeBytes(1).ok());
  EXPECT_FALSE(send(0).ok());
  EXPECT_EQ(WaitForHealth(*server, "NOT_SERVING"), "NOT_SERVING");
  EXPECT_GT(server->store().stats().failing_writes, 0);
  // For a while (any length: nothing is expected to change) the health check's own probe
  // write fails too.
  EXPECT_EQ(WaitForHealth(*server, "SERVING", std::chrono::seconds(1)), "NOT_SERVING")
      << "the probe must fail too";

  // The operator frees space; nobody writes, yet the server notices and serves again.
  ASSERT_TRUE(server->store().SetMaxSizeBytes(0).ok());
  EXPECT_EQ(WaitForHealth(*server, "SERVING"), "SERVING");
  EXPECT_TRUE(send(-1).ok());
  EXPECT_EQ(*server->store().samples().CountSamples(), static_cast<int64_t>(samples.size()));
}

// Found by the soak (tests/soak): every new batch woke the client from its backoff, so a
// gateway under load retried a down or full server hundreds of times a second instead of
// backing off. Each retry must wait at least the backoff it announced, samples arriving or not.
TEST(IngestFailureTest, TheClientWaitsItsWholeBackoffWhileSamplesKeepArriving) {
  client::Connection nobody;  // a free port where no server listens: every connection fails
  nobody.server = absl::StrCat("127.0.0.1:", test::FreeLoopbackPort());
  std::mutex mu;
  std::vector<std::pair<std::chrono::steady_clock::time_point, client::RetryEvent>> retries;
  client::GatewayOptions options;
  options.gateway_id = "gw-1";
  options.batch_size = 1;  // every Add seals a batch and notifies the stream's thread
  options.linger = std::chrono::milliseconds(0);
  options.max_buffered_batches = 1 << 20;
  options.initial_backoff = options.max_backoff = std::chrono::milliseconds(150);
  options.max_reconnects = 4;
  options.on_retry = [&](const client::RetryEvent& e) {
    std::lock_guard lock(mu);
    retries.emplace_back(std::chrono::steady_clock::now(), e);
  };
  client::GatewayStream stream(nobody, options);
  for (const RangingSample& s : ManySamples(200, 3)) {  // one sample every 2 ms until it gives up
    if (!stream.Add(s).ok()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(stream.Close().code(), absl::StatusCode::kUnavailable);
  std::lock_guard lock(mu);
  ASSERT_EQ(retries.size(), 4u);
  for (size_t k = 1; k < retries.size(); ++k) {
    EXPECT_GE(retries[k].first - retries[k - 1].first, retries[k - 1].second.backoff)
        << "retry " << k + 1 << " came before the backoff retry " << k << " announced";
  }
}

}  // namespace
}  // namespace uwb
