// Test support for the ingest-integrity and stream-lifecycle tests: simulated samples, a
// GatewayStream run to completion, and raw calls the client library never makes (a typed
// ingest stream with a deadline, position-watch probes, and byte-level calls through
// grpc::GenericStub for bytes that are not a protobuf). Every call has a deadline, so a hang
// fails the test instead of blocking it. Not thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "client/connection.h"
#include "client/gateway_stream.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "server/core/ranging_sample.h"
#include "uwb/v1/ingest.grpc.pb.h"

namespace uwb::test {

inline constexpr std::chrono::seconds kCallDeadline{30};

// The paper's jig: 4 devices, 6 pairs, `per_pair` exchanges each, seqs 1..6*per_pair.
std::vector<RangingSample> JigSamples(int per_pair, uint64_t seed);

// Sends `samples` with a GatewayStream (at most 3 reconnects) and closes it; the close status
// is checked with EXPECT.
client::IngestTotals SendAll(const std::string& server, const std::string& token,
                             const std::vector<RangingSample>& samples,
                             const std::string& gateway = "gw-1", int batch_size = 500);

std::shared_ptr<grpc::Channel> PlainChannel(int port);

// One Ingest.StreamSamples call with the generated stub. It waits for the connection (a slow
// first connect is not a failure of the call) up to the call's deadline.
class RawIngest {
 public:
  RawIngest(int port, const std::string& token);
  bool Write(const v1::SampleBatch& batch) { return stream_->Write(batch); }
  // The next ack, or nullopt when the server ended the stream.
  std::optional<v1::BatchAck> Read();
  // Half-closes, reads what is left and returns the status.
  grpc::Status Finish();
  void Cancel() { context_.TryCancel(); }
  // The server's trailing metadata, once Finish returned.
  const std::multimap<grpc::string_ref, grpc::string_ref>& Trailers() const {
    return context_.GetServerTrailingMetadata();
  }

 private:
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Ingest::Stub> stub_;
  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::SampleBatch, v1::BatchAck>> stream_;
};

// A batch of `gateway` holding `samples`.
v1::SampleBatch BatchOf(const std::string& gateway, uint64_t batch_seq,
                        const std::vector<RangingSample>& samples);

// Opens Positioning.WatchPositions (no fixes are ever produced in these tests) and waits `hold`:
// DEADLINE_EXCEEDED means the server accepted the watch and held it; anything else is how the
// server refused it.
grpc::Status ProbeWatch(int port, const std::string& token, std::chrono::milliseconds hold);

// Probes until the answer's code is `want`, at most `attempts` times; returns the last answer.
grpc::Status ProbeWatchUntil(int port, const std::string& token, grpc::StatusCode want,
                             int attempts, std::chrono::milliseconds hold);

// Sets up a call on `connection`: it waits for its channel's connection (a fresh channel's first
// attempt may fail on a loaded machine before the call is even sent), its deadline only ends a
// hang (60 s), and it carries the connection's token.
inline void ReadyCall(const client::Connection& connection, grpc::ClientContext& context) {
  context.set_wait_for_ready(true);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  client::AttachToken(connection, context);
}

// Polls `done` every few milliseconds until it holds; false if that takes `limit` (a bound
// against a hang, not a timing the caller relies on).
template <typename Done>
bool PollUntil(Done done, std::chrono::seconds limit = std::chrono::seconds(60)) {
  const auto until = std::chrono::steady_clock::now() + limit;
  while (!done()) {
    if (std::chrono::steady_clock::now() >= until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

// Reads a server-streaming call that sends nothing while the server holds it (a watch with
// nothing to report) until it ends, and cancels it as soon as `held()` is true, i.e. once the
// server holds it (UwbServer::stream_limits() counts it). Returns how the server refused the
// call, or CANCELLED: the server took it. No timing is involved: give `context` wait_for_ready
// (so a slow connect is no refusal) and a deadline (only against a hang) before the call starts,
// and make sure `held()` is false until this call is held (no other stream counted).
template <typename Message>
grpc::Status ReadUntilHeld(grpc::ClientContext& context,
                           grpc::ClientReaderInterface<Message>& reader,
                           const std::function<bool()>& held) {
  std::mutex mu;
  std::condition_variable cv;
  bool ended = false;
  std::thread canceller([&] {
    std::unique_lock lock(mu);
    while (!ended) {
      if (held()) {
        context.TryCancel();
        return;
      }
      cv.wait_for(lock, std::chrono::milliseconds(2));  // polls `held`; `ended` wakes it
    }
  });
  for (Message m; reader.Read(&m);) {
  }
  {
    std::lock_guard lock(mu);
    ended = true;
  }
  cv.notify_all();
  canceller.join();
  return reader.Finish();
}

// Positioning.WatchPositions (wait_for_ready, kCallDeadline) read with ReadUntilHeld: CANCELLED
// when the server took the watch, else its refusal.
grpc::Status WatchUntilHeld(int port, const std::string& token, const std::function<bool()>& held);

// A byte-level streaming call (grpc::GenericStub on a completion queue), one operation at a
// time, each bounded by the call's deadline.
class GenericCall {
 public:
  GenericCall(int port, const std::string& method, const std::string& token);
  ~GenericCall();
  bool Write(const std::string& bytes);
  std::optional<std::string> Read();
  grpc::Status Finish();

 private:
  bool Wait(void* tag);

  std::shared_ptr<grpc::Channel> channel_;
  grpc::GenericStub stub_;
  grpc::ClientContext context_;
  grpc::CompletionQueue cq_;
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call_;
  bool started_ = false;
};

// One unary call with `bytes` as the request; the response bytes go to `response`.
grpc::Status GenericUnary(int port, const std::string& method, const std::string& token,
                          const std::string& bytes, std::string* response);

}  // namespace uwb::test
