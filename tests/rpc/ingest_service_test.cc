// Ingest through a real server on loopback into a real SQLite file.
#include <algorithm>
#include <map>

#include "absl/strings/str_cat.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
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

std::vector<RangingSample> SimulatedSamples(int samples_per_pair, uint64_t seed = 1) {
  sim::JigParams jig;
  jig.samples_per_pair = samples_per_pair;
  return sim::SimulateJig(jig, {}, {}, seed).samples;
}

client::IngestTotals Send(const UwbServer& server, const std::vector<RangingSample>& samples,
                          const std::string& gateway = "gw-1", int batch_size = 500) {
  client::GatewayOptions options;
  options.gateway_id = gateway;
  options.batch_size = batch_size;
  options.max_reconnects = 3;
  client::GatewayStream stream(ConnectionTo(server, kGatewayToken), options);
  for (size_t k = 0; k < samples.size(); ++k) {
    EXPECT_TRUE(stream.Add(samples[k], static_cast<int64_t>(k)).ok());
  }
  const absl::Status closed = stream.Close();
  EXPECT_TRUE(closed.ok()) << closed;
  return stream.totals();
}

std::vector<RangingSample> Stored(UwbServer& server) {
  absl::StatusOr<std::vector<RangingSample>> stored =
      server.store().samples().ReadSamples(storage::SampleQuery{});
  EXPECT_TRUE(stored.ok()) << stored.status();
  return stored.ok() ? *stored : std::vector<RangingSample>{};
}

TEST(IngestServiceTest, WhatWasSentIsWhatIsStoredBitForBit) {
  TempDir dir("ingest-roundtrip");
  auto server = StartServer(dir, test::WithTestTokens());
  const std::vector<RangingSample> sent = SimulatedSamples(300);
  const client::IngestTotals totals = Send(*server, sent, "gw-1", 250);
  EXPECT_EQ(totals.accepted, static_cast<int64_t>(sent.size()));
  EXPECT_EQ(totals.duplicates, 0);
  EXPECT_EQ(totals.rejected, 0);
  EXPECT_EQ(totals.batches_acked, static_cast<int64_t>((sent.size() + 249) / 250));
  std::vector<RangingSample> stored = Stored(*server);
  auto by_seq = [](const RangingSample& a, const RangingSample& b) { return *a.seq < *b.seq; };
  std::sort(stored.begin(), stored.end(), by_seq);
  ASSERT_EQ(stored.size(), sent.size());
  for (size_t k = 0; k < sent.size(); ++k) ASSERT_EQ(stored[k], sent[k]) << "sample " << k;
}

TEST(IngestServiceTest, ResendingIsCountedAsDuplicatesAndStoredOnce) {
  TempDir dir("ingest-dupes");
  auto server = StartServer(dir);
  const std::vector<RangingSample> sent = SimulatedSamples(100);
  EXPECT_EQ(Send(*server, sent).accepted, 600);
  const client::IngestTotals again = Send(*server, sent);
  EXPECT_EQ(again.accepted, 0);
  EXPECT_EQ(again.duplicates, 600);
  EXPECT_EQ(Stored(*server).size(), 600u);
}

TEST(IngestServiceTest, SamplesWithoutSeqAreDedupedByContent) {
  TempDir dir("ingest-noseq");
  auto server = StartServer(dir);
  std::vector<RangingSample> sent = SimulatedSamples(50);
  for (RangingSample& s : sent) s.seq.reset();
  EXPECT_EQ(Send(*server, sent).accepted, 300);
  EXPECT_EQ(Send(*server, sent).duplicates, 300);
  for (const RangingSample& s : Stored(*server)) {
    EXPECT_FALSE(s.seq.has_value()) << "a seq the store derived reads back as none";
  }
}

TEST(IngestServiceTest, BadSamplesAreRejectedWithReasonsAndGoodOnesKept) {
  TempDir dir("ingest-bad");
  auto server = StartServer(dir);
  std::vector<RangingSample> sent = SimulatedSamples(10);        // 60 samples
  sent[3].responder = sent[3].initiator;                         // self-ranging
  sent[7].timestamps.resp_tx = sent[7].timestamps.poll_rx - 10;  // reply wraps to ~17 s
  sent[11].initiator = "bad id!";
  sent[19].timestamps.final_rx = kTimestampModulus + 5;  // wider than 40 bits
  const client::IngestTotals totals = Send(*server, sent, "gw-1", 25);
  EXPECT_EQ(totals.accepted, 56);
  EXPECT_EQ(totals.rejected, 4);
  ASSERT_EQ(totals.rejections.size(), 4u);
  std::map<int64_t, client::Rejection> by_tag;
  for (const client::Rejection& r : totals.rejections) by_tag[r.tag] = r;
  EXPECT_EQ(by_tag.at(3).field, "responder");
  EXPECT_NE(by_tag.at(3).reason.find("cannot range with itself"), std::string::npos);
  EXPECT_EQ(by_tag.at(7).field, "reply1");
  EXPECT_EQ(by_tag.at(11).field, "initiator");
  EXPECT_NE(by_tag.at(11).reason.find("contains ' '"), std::string::npos) << by_tag.at(11).reason;
  EXPECT_EQ(by_tag.at(19).field, "final_rx");
  EXPECT_EQ(Stored(*server).size(), 56u);
}

TEST(IngestServiceTest, UnknownDevicesRejectedWhenThePolicySaysSo) {
  TempDir dir("ingest-unknown");
  ServerConfig config;
  config.ingest.policy.unknown_devices = ingest::UnknownDevicePolicy::kReject;
  auto server = StartServer(dir, config);
  for (const char* id : {"A0", "A1"}) {
    Device device;
    device.id = id;
    ASSERT_TRUE(server->store().fleet().UpsertDevice(device).ok());
  }
  const client::IngestTotals totals = Send(*server, SimulatedSamples(5));  // A0..A2, T0
  EXPECT_EQ(totals.accepted, 5);                                           // only A0 -> A1
  EXPECT_EQ(totals.rejected, 25);
  EXPECT_NE(totals.rejections[0].reason.find("is not registered"), std::string::npos);
}

// Raw stream access for messages the client library would never send.
grpc::Status SendRaw(const UwbServer& server, const v1::SampleBatch& batch,
                     std::vector<v1::BatchAck>* acks) {
  auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", server.port()),
                                     grpc::InsecureChannelCredentials());
  auto stub = v1::Ingest::NewStub(channel);
  grpc::ClientContext context;
  auto stream = stub->StreamSamples(&context);
  stream->Write(batch);
  stream->WritesDone();
  v1::BatchAck ack;
  while (stream->Read(&ack)) acks->push_back(ack);
  return stream->Finish();
}

TEST(IngestServiceTest, MalformedBatchEndsTheStreamWithInvalidArgument) {
  TempDir dir("ingest-malformed");
  auto server = StartServer(dir);
  v1::SampleBatch batch;
  batch.set_batch_seq(4);
  wire::SampleToProto(SimulatedSamples(1)[0], batch.add_samples());
  std::vector<v1::BatchAck> acks;
  const grpc::Status status = SendRaw(*server, batch, &acks);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("batch 4: gateway_id"), std::string::npos)
      << status.error_message();
  EXPECT_TRUE(acks.empty());
}

TEST(IngestServiceTest, TooManySamplesInOneBatchIsRefused) {
  TempDir dir("ingest-toomany");
  ServerConfig config;
  config.ingest.policy.max_samples_per_batch = 100;
  auto server = StartServer(dir, config);
  v1::SampleBatch batch;
  batch.set_gateway_id("gw-1");
  for (const RangingSample& s : SimulatedSamples(20)) wire::SampleToProto(s, batch.add_samples());
  std::vector<v1::BatchAck> acks;
  const grpc::Status status = SendRaw(*server, batch, &acks);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("at most 100 per batch"), std::string::npos)
      << status.error_message();
}

TEST(IngestServiceTest, OversizedMessageIsRefused) {
  TempDir dir("ingest-oversized");
  ServerConfig config;
  config.max_message_bytes = 64 * 1024;
  auto server = StartServer(dir, config);
  v1::SampleBatch batch;
  batch.set_gateway_id("gw-1");
  for (const RangingSample& s : SimulatedSamples(400)) wire::SampleToProto(s, batch.add_samples());
  ASSERT_GT(batch.ByteSizeLong(), 64u * 1024);
  std::vector<v1::BatchAck> acks;
  const grpc::Status status = SendRaw(*server, batch, &acks);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
  EXPECT_EQ(Stored(*server).size(), 0u);
}

}  // namespace
}  // namespace uwb
