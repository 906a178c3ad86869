// GatewayStream on its own, against a scripted Ingest service on loopback (real gRPC, no store):
// batching and linger, acknowledgement order and tags, resending what a dropped stream left
// unacknowledged with the same batch numbers, rejections back to their tags, and errors that
// retrying cannot fix ending the stream at once.
#include "client/gateway_stream.h"

#include <chrono>
#include <deque>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "uwb/v1/ingest.grpc.pb.h"

namespace uwb::client {
namespace {

using std::chrono::milliseconds;

// Acknowledges every batch (rejecting samples whose initiator is "BAD") until the script says
// to end a stream: `drop_after[k]` batches acknowledged on stream k, then that stream ends with
// `drop_status`. Records every batch it reads.
class ScriptedIngest final : public v1::Ingest::Service {
 public:
  struct Seen {
    int stream = 0;
    uint64_t batch_seq = 0;
    int samples = 0;
  };

  std::vector<int> drop_after;
  grpc::Status drop_status{grpc::StatusCode::UNAVAILABLE, "scripted: the server went away"};

  grpc::Status StreamSamples(
      grpc::ServerContext*,
      grpc::ServerReaderWriter<v1::BatchAck, v1::SampleBatch>* stream) override {
    int number = 0;
    {
      std::lock_guard lock(mu_);
      number = streams_++;
    }
    const int limit = number < static_cast<int>(drop_after.size()) ? drop_after[number] : -1;
    int acked = 0;
    for (v1::SampleBatch batch; stream->Read(&batch);) {
      {
        std::lock_guard lock(mu_);
        seen_.push_back({number, batch.batch_seq(), batch.samples_size()});
      }
      if (limit >= 0 && acked == limit) return drop_status;
      v1::BatchAck ack;
      ack.set_gateway_id(batch.gateway_id());
      ack.set_batch_seq(batch.batch_seq());
      for (int k = 0; k < batch.samples_size(); ++k) {
        if (batch.samples(k).initiator() == "BAD") {
          v1::SampleRejection* r = ack.add_rejections();
          r->set_index(k);
          r->set_field("initiator");
          r->set_reason("scripted: not a device");
        }
      }
      ack.set_rejected(ack.rejections_size());
      ack.set_accepted(batch.samples_size() - ack.rejections_size());
      stream->Write(ack);
      ++acked;
    }
    return grpc::Status::OK;
  }

  std::vector<Seen> seen() const {
    std::lock_guard lock(mu_);
    return seen_;
  }
  int streams() const {
    std::lock_guard lock(mu_);
    return streams_;
  }

 private:
  mutable std::mutex mu_;
  int streams_ = 0;
  std::vector<Seen> seen_;
};

class GatewayStreamTest : public ::testing::Test {
 protected:
  void Start() {
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(&service_);
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    connection_.server = absl::StrCat("127.0.0.1:", port_);
  }
  void TearDown() override {
    if (server_) server_->Shutdown(std::chrono::system_clock::now() + milliseconds(500));
  }

  GatewayOptions Options() {
    GatewayOptions o;
    o.gateway_id = "gw-test";
    o.batch_size = 10;
    o.linger = milliseconds(0);
    o.initial_backoff = milliseconds(10);
    o.max_backoff = milliseconds(20);
    return o;
  }

  static RangingSample Sample(int k, const std::string& initiator = "T0") {
    RangingSample s;
    s.initiator = initiator;
    s.responder = "A0";
    s.timestamps = {uint64_t(k), 2, 3, 4, 5, 6};
    s.seq = k + 1;
    return s;
  }

  ScriptedIngest service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  Connection connection_;
};

TEST_F(GatewayStreamTest, SamplesGoInNumberedBatchesAndAcksComeBackInOrderWithTheirTags) {
  Start();
  std::mutex mu;
  std::vector<int64_t> acked_tags;
  GatewayOptions options = Options();
  options.on_acked = [&](const std::vector<int64_t>& tags) {
    std::lock_guard lock(mu);
    acked_tags.insert(acked_tags.end(), tags.begin(), tags.end());
  };
  GatewayStream stream(connection_, options);
  for (int k = 0; k < 25; ++k) ASSERT_TRUE(stream.Add(Sample(k), 100 + k).ok());
  ASSERT_TRUE(stream.Close().ok());
  const std::vector<ScriptedIngest::Seen> seen = service_.seen();
  ASSERT_EQ(seen.size(), 3u);
  for (size_t k = 0; k < seen.size(); ++k) EXPECT_EQ(seen[k].batch_seq, k + 1);
  EXPECT_EQ(seen[0].samples, 10);
  EXPECT_EQ(seen[2].samples, 5);  // the partial batch, sent by Close
  EXPECT_EQ(stream.totals().accepted, 25);
  EXPECT_EQ(stream.totals().batches_acked, 3);
  ASSERT_EQ(acked_tags.size(), 25u);
  for (int k = 0; k < 25; ++k) EXPECT_EQ(acked_tags[k], 100 + k);
}

TEST_F(GatewayStreamTest, APartialBatchIsSentAfterTheLinger) {
  Start();
  GatewayOptions options = Options();
  options.batch_size = 100;
  // Long enough that three Adds in a row always come within it (they take microseconds; the
  // batching below is only asserted when they did), short enough to keep the test quick.
  options.linger = milliseconds(1000);
  GatewayStream stream(connection_, options);
  const auto first_add = std::chrono::steady_clock::now();
  for (int k = 0; k < 3; ++k) ASSERT_TRUE(stream.Add(Sample(k)).ok());
  // The batch's linger started inside the first Add, so it cannot have run out before this.
  const bool adds_within_linger = std::chrono::steady_clock::now() - first_add < options.linger;
  // No Flush: the linger timer sends it. (The 60 s only end a hang.)
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (service_.seen().empty() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(milliseconds(1));
  }
  ASSERT_FALSE(service_.seen().empty()) << "not sent without Flush";
  EXPECT_GE(std::chrono::steady_clock::now() - first_add, options.linger)
      << "sent before its linger was over";
  if (!adds_within_linger) {
    GTEST_SKIP() << "the machine stalled for the whole linger between two Adds: the batch was "
                    "rightly split, so the batching is not checked this run";
  }
  ASSERT_EQ(service_.seen().size(), 1u);
  EXPECT_EQ(service_.seen()[0].samples, 3);
  ASSERT_TRUE(stream.Close().ok());
}

TEST_F(GatewayStreamTest, WhatADroppedStreamLeftUnacknowledgedIsResentWithItsNumbers) {
  service_.drop_after = {1};  // stream 0 acknowledges batch 1, then ends
  Start();
  std::vector<RetryEvent> retries;
  GatewayOptions options = Options();
  options.max_in_flight = 1;  // one batch on the wire at a time: the script is exact
  options.on_retry = [&](const RetryEvent& e) { retries.push_back(e); };
  GatewayStream stream(connection_, options);
  for (int k = 0; k < 30; ++k) ASSERT_TRUE(stream.Add(Sample(k)).ok());
  ASSERT_TRUE(stream.Close().ok());
  const std::vector<ScriptedIngest::Seen> seen = service_.seen();
  // Stream 0 read batches 1 and 2 (and acknowledged 1); stream 1 got 2 again, then 3.
  ASSERT_EQ(seen.size(), 4u);
  EXPECT_EQ(seen[1].stream, 0);
  EXPECT_EQ(seen[1].batch_seq, 2u);
  EXPECT_EQ(seen[2].stream, 1);
  EXPECT_EQ(seen[2].batch_seq, 2u);
  EXPECT_EQ(seen[3].batch_seq, 3u);
  EXPECT_EQ(stream.totals().accepted, 30);  // every sample acknowledged exactly once
  EXPECT_EQ(stream.totals().reconnects, 1);
  ASSERT_EQ(retries.size(), 1u);
  EXPECT_EQ(retries[0].attempt, 1);
  EXPECT_EQ(retries[0].status.code(), absl::StatusCode::kUnavailable);
  EXPECT_GE(retries[0].unacked_batches, 1u);
}

TEST_F(GatewayStreamTest, RejectionsComeBackWithTheCallersTags) {
  Start();
  GatewayStream stream(connection_, Options());
  ASSERT_TRUE(stream.Add(Sample(0), 7).ok());
  ASSERT_TRUE(stream.Add(Sample(1, "BAD"), 8).ok());
  ASSERT_TRUE(stream.Close().ok());
  const IngestTotals t = stream.totals();
  EXPECT_EQ(t.accepted, 1);
  EXPECT_EQ(t.rejected, 1);
  ASSERT_EQ(t.rejections.size(), 1u);
  EXPECT_EQ(t.rejections[0].tag, 8);
  EXPECT_EQ(t.rejections[0].field, "initiator");
}

TEST_F(GatewayStreamTest, AnErrorRetryingCannotFixEndsTheStreamAtOnce) {
  service_.drop_after = {0};
  service_.drop_status = grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "scripted: bad token");
  Start();
  int retries = 0;
  GatewayOptions options = Options();
  options.on_retry = [&](const RetryEvent&) { ++retries; };
  GatewayStream stream(connection_, options);
  ASSERT_TRUE(stream.Add(Sample(0)).ok());
  const absl::Status flushed = stream.Flush();
  EXPECT_EQ(flushed.code(), absl::StatusCode::kUnauthenticated) << flushed;
  EXPECT_EQ(retries, 0);
  EXPECT_EQ(service_.streams(), 1);
  EXPECT_FALSE(stream.Add(Sample(1)).ok()) << "a stream failed for good takes no more samples";
}

TEST_F(GatewayStreamTest, ReconnectsAreBoundedWhenAsked) {
  service_.drop_after = {0, 0, 0, 0};
  Start();
  GatewayOptions options = Options();
  options.max_reconnects = 2;
  GatewayStream stream(connection_, options);
  ASSERT_TRUE(stream.Add(Sample(0)).ok());
  const absl::Status flushed = stream.Flush();
  EXPECT_EQ(flushed.code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(flushed.message().find("gave up after 3"), absl::string_view::npos) << flushed;
  EXPECT_EQ(service_.streams(), 3);
}

}  // namespace
}  // namespace uwb::client
