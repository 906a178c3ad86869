#include "tests/rpc/integrity_support.h"

#include "absl/strings/str_cat.h"
#include "client/connection.h"
#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "server/wire/sample_convert.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb::test {
namespace {

std::chrono::system_clock::time_point Deadline() {
  return std::chrono::system_clock::now() + kCallDeadline;
}

void AttachBearer(const std::string& token, grpc::ClientContext& context) {
  if (!token.empty()) context.AddMetadata("authorization", absl::StrCat("Bearer ", token));
}

grpc::ByteBuffer ToBuffer(const std::string& bytes) {
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

std::string FromBuffer(const grpc::ByteBuffer& buffer) {
  std::vector<grpc::Slice> slices;
  std::string out;
  if (!buffer.Dump(&slices).ok()) return out;
  for (const grpc::Slice& s : slices) {
    out.append(reinterpret_cast<const char*>(s.begin()), s.size());
  }
  return out;
}

}  // namespace

std::vector<RangingSample> JigSamples(int per_pair, uint64_t seed) {
  sim::JigParams jig;
  jig.samples_per_pair = per_pair;
  return sim::SimulateJig(jig, {}, {}, seed).samples;
}

client::IngestTotals SendAll(const std::string& server, const std::string& token,
                             const std::vector<RangingSample>& samples, const std::string& gateway,
                             int batch_size) {
  client::Connection connection;
  connection.server = server;
  connection.token = token;
  client::GatewayOptions options;
  options.gateway_id = gateway;
  options.batch_size = batch_size;
  options.max_reconnects = 3;
  client::GatewayStream stream(connection, options);
  for (size_t k = 0; k < samples.size(); ++k) {
    const absl::Status added = stream.Add(samples[k], static_cast<int64_t>(k));
    EXPECT_TRUE(added.ok()) << added;
    if (!added.ok()) break;
  }
  const absl::Status closed = stream.Close();
  EXPECT_TRUE(closed.ok()) << closed;
  return stream.totals();
}

std::shared_ptr<grpc::Channel> PlainChannel(int port) {
  return grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials());
}

RawIngest::RawIngest(int port, const std::string& token)
    : channel_(PlainChannel(port)), stub_(v1::Ingest::NewStub(channel_)) {
  context_.set_deadline(Deadline());
  context_.set_wait_for_ready(true);
  AttachBearer(token, context_);
  stream_ = stub_->StreamSamples(&context_);
}

std::optional<v1::BatchAck> RawIngest::Read() {
  v1::BatchAck ack;
  if (!stream_->Read(&ack)) return std::nullopt;
  return ack;
}

grpc::Status RawIngest::Finish() {
  stream_->WritesDone();
  for (v1::BatchAck ack; stream_->Read(&ack);) {
  }
  return stream_->Finish();
}

v1::SampleBatch BatchOf(const std::string& gateway, uint64_t batch_seq,
                        const std::vector<RangingSample>& samples) {
  v1::SampleBatch batch;
  batch.set_gateway_id(gateway);
  batch.set_batch_seq(batch_seq);
  for (const RangingSample& s : samples) wire::SampleToProto(s, batch.add_samples());
  return batch;
}

grpc::Status ProbeWatch(int port, const std::string& token, std::chrono::milliseconds hold) {
  auto stub = v1::Positioning::NewStub(PlainChannel(port));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + hold);
  AttachBearer(token, context);
  auto reader = stub->WatchPositions(&context, v1::WatchPositionsRequest());
  for (v1::TagPosition p; reader->Read(&p);) {
  }
  return reader->Finish();
}

grpc::Status ProbeWatchUntil(int port, const std::string& token, grpc::StatusCode want,
                             int attempts, std::chrono::milliseconds hold) {
  grpc::Status last;
  for (int k = 0; k < attempts; ++k) {
    last = ProbeWatch(port, token, hold);
    if (last.error_code() == want) break;
  }
  return last;
}

grpc::Status WatchUntilHeld(int port, const std::string& token, const std::function<bool()>& held) {
  auto stub = v1::Positioning::NewStub(PlainChannel(port));
  grpc::ClientContext context;
  context.set_deadline(Deadline());
  context.set_wait_for_ready(true);
  AttachBearer(token, context);
  auto reader = stub->WatchPositions(&context, v1::WatchPositionsRequest());
  return ReadUntilHeld(context, *reader, held);
}

GenericCall::GenericCall(int port, const std::string& method, const std::string& token)
    : channel_(PlainChannel(port)), stub_(channel_) {
  context_.set_deadline(Deadline());
  AttachBearer(token, context_);
  call_ = stub_.PrepareCall(&context_, method, &cq_);
  call_->StartCall(this);
  started_ = Wait(this);
}

GenericCall::~GenericCall() {
  context_.TryCancel();
  cq_.Shutdown();
  void* tag = nullptr;
  bool ok = false;
  while (cq_.Next(&tag, &ok)) {
  }
}

bool GenericCall::Wait(void* want) {
  void* tag = nullptr;
  bool ok = false;
  // The call's deadline bounds every operation; this bound only guards against a lost tag.
  const auto status = cq_.AsyncNext(&tag, &ok, Deadline());
  EXPECT_EQ(status, grpc::CompletionQueue::GOT_EVENT) << "an operation did not complete";
  EXPECT_EQ(tag, want);
  return status == grpc::CompletionQueue::GOT_EVENT && ok;
}

bool GenericCall::Write(const std::string& bytes) {
  if (!started_) return false;
  call_->Write(ToBuffer(bytes), &cq_);
  return Wait(&cq_);
}

std::optional<std::string> GenericCall::Read() {
  if (!started_) return std::nullopt;
  grpc::ByteBuffer buffer;
  call_->Read(&buffer, &context_);
  if (!Wait(&context_)) return std::nullopt;
  return FromBuffer(buffer);
}

grpc::Status GenericCall::Finish() {
  grpc::Status status;
  call_->Finish(&status, &status);
  Wait(&status);
  return status;
}

grpc::Status GenericUnary(int port, const std::string& method, const std::string& token,
                          const std::string& bytes, std::string* response) {
  auto channel = PlainChannel(port);
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(Deadline());
  AttachBearer(token, context);
  grpc::CompletionQueue cq;
  auto call = stub.PrepareUnaryCall(&context, method, ToBuffer(bytes), &cq);
  call->StartCall();
  grpc::ByteBuffer reply;
  grpc::Status status;
  call->Finish(&reply, &status, &status);
  void* tag = nullptr;
  bool ok = false;
  const auto next = cq.AsyncNext(&tag, &ok, Deadline());
  EXPECT_EQ(next, grpc::CompletionQueue::GOT_EVENT) << "the call did not complete";
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  if (response != nullptr) *response = FromBuffer(reply);
  return status;
}

}  // namespace uwb::test
