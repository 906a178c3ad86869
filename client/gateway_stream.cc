#include "client/gateway_stream.h"

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "server/wire/sample_convert.h"
#include "server/wire/status.h"
#include "uwb/v1/ingest.grpc.pb.h"

namespace uwb::client {
namespace {

struct Batch {
  v1::SampleBatch proto;
  std::vector<int64_t> tags;  // one per sample
};

// Errors that resending cannot fix. RESOURCE_EXHAUSTED is one only for a batch larger than the
// server's message limit (gRPC's own "larger than max"); the server's stream limit is also
// RESOURCE_EXHAUSTED and frees up (e.g. once keepalive drops this gateway's dead connection).
bool IsPermanent(const grpc::Status& status) {
  switch (status.error_code()) {
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
    case grpc::StatusCode::UNIMPLEMENTED:
      return true;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return status.error_message().find("larger than max") != std::string::npos;
    default:
      return false;
  }
}

}  // namespace

std::string DescribeRetry(const std::string& gateway, const RetryEvent& e) {
  return absl::StrCat("gateway ", gateway, ": stream ended (",
                      absl::StatusCodeToString(e.status.code()), ": ", e.status.message(),
                      "); retry ", e.attempt, " in ",
                      absl::FormatDuration(absl::FromChrono(e.backoff)), ", ", e.unacked_batches,
                      " batches to resend");
}

struct GatewayStream::State {
  Connection connection;
  GatewayOptions options;
  std::unique_ptr<v1::Ingest::Stub> stub;

  mutable std::mutex mu;
  std::condition_variable cv;
  std::deque<Batch> unacked;  // oldest first; [0, sent) are on the current stream
  size_t sent = 0;
  bool stream_broken = false;
  Batch building;
  std::chrono::steady_clock::time_point building_since;  // when its first sample was added
  uint64_t next_batch_seq = 1;
  bool closing = false;
  absl::Status fatal;
  IngestTotals totals;
  std::thread worker;
  std::thread linger;

  // Seals the partial batch once it has lingered long enough and there is room for it (never
  // waits for room itself: Add's Seal does, and two sealers waiting at once could race).
  void LingerLoop() {
    std::unique_lock lock(mu);
    while (!closing) {
      if (building.proto.samples_size() == 0 || !fatal.ok()) {
        cv.wait(lock);
        continue;
      }
      const auto due = building_since + options.linger;
      if (std::chrono::steady_clock::now() < due) {
        cv.wait_until(lock, due);
      } else if (unacked.size() < static_cast<size_t>(options.max_buffered_batches)) {
        Seal(lock);
      } else {
        cv.wait(lock);  // an ack makes room
      }
    }
  }

  // Moves the partial batch into the send queue. Caller holds `mu` (as `lock`).
  void Seal(std::unique_lock<std::mutex>& lock) {
    if (building.proto.samples_size() == 0) return;
    cv.wait(lock, [&] {
      return !fatal.ok() || unacked.size() < static_cast<size_t>(options.max_buffered_batches);
    });
    if (!fatal.ok()) return;
    building.proto.set_gateway_id(options.gateway_id);
    building.proto.set_batch_seq(next_batch_seq++);
    unacked.push_back(std::move(building));
    building = Batch();
    cv.notify_all();
  }

  void Acknowledge(const v1::BatchAck& ack) {
    const Batch& batch = unacked.front();
    totals.samples_acked += batch.proto.samples_size();
    totals.accepted += ack.accepted();
    totals.duplicates += ack.duplicates();
    totals.rejected += ack.rejected();
    totals.reused_seq += ack.reused_seq();
    ++totals.batches_acked;
    for (const v1::SampleRejection& r : ack.rejections()) {
      if (totals.rejections.size() >= 1000) break;
      const int64_t tag = r.index() < batch.tags.size() ? batch.tags[r.index()] : -1;
      totals.rejections.push_back({tag, r.field(), r.reason()});
    }
    unacked.pop_front();
    --sent;
  }

  // One connection: resend what is unacknowledged, then stream new batches until it breaks or
  // the client closes. Returns the stream's final status; `*closed_idle`: the server ended it as
  // idle (wire::kStreamEndKey), so what it did not acknowledge it never read.
  grpc::Status RunStream(bool* closed_idle) {
    grpc::ClientContext context;
    AttachToken(connection, context);
    std::unique_ptr<grpc::ClientReaderWriter<v1::SampleBatch, v1::BatchAck>> stream =
        stub->StreamSamples(&context);
    {
      std::lock_guard lock(mu);
      sent = 0;
      stream_broken = false;
    }
    std::thread reader([&] {
      v1::BatchAck ack;
      std::vector<int64_t> acked_tags;
      while (stream->Read(&ack)) {
        {
          std::lock_guard lock(mu);
          if (sent == 0 || unacked.front().proto.batch_seq() != ack.batch_seq()) {
            context.TryCancel();  // out of order: start over on a new stream
            break;
          }
          if (options.on_acked) acked_tags = unacked.front().tags;
          Acknowledge(ack);
          cv.notify_all();
        }
        if (options.on_acked) options.on_acked(acked_tags);
      }
      std::lock_guard lock(mu);
      stream_broken = true;
      cv.notify_all();
    });
    while (true) {
      std::unique_lock lock(mu);
      cv.wait(lock, [&] {
        return stream_broken || (closing && unacked.empty()) ||
               (sent < unacked.size() && sent < static_cast<size_t>(options.max_in_flight));
      });
      if (stream_broken || (closing && unacked.empty())) break;
      const v1::SampleBatch* next = &unacked[sent].proto;  // stays put until acknowledged
      ++sent;
      lock.unlock();
      if (!stream->Write(*next)) break;
    }
    stream->WritesDone();
    reader.join();
    const grpc::Status status = stream->Finish();
    const auto& trailers = context.GetServerTrailingMetadata();
    const auto end = trailers.find(wire::kStreamEndKey);
    *closed_idle = end != trailers.end() && end->second == wire::kStreamEndIdle;
    return status;
  }

  void Run() {
    int failures = 0;
    auto backoff = options.initial_backoff;
    while (true) {
      {
        std::unique_lock lock(mu);
        cv.wait(lock, [&] { return closing || !unacked.empty(); });
        if (closing && unacked.empty()) return;
      }
      const int64_t acked_before = totals_acked();
      bool closed_idle = false;
      const grpc::Status status = RunStream(&closed_idle);
      std::unique_lock lock(mu);
      if (closing && unacked.empty()) return;
      // The server closed a stream with nothing to resend (idle, or shutting down between
      // batches): not a failure; reconnect when there is data.
      if (unacked.empty() && status.error_code() == grpc::StatusCode::UNAVAILABLE) continue;
      // Closed as idle just as a batch was written: the server never read it. Resent at once
      // on a new stream; nothing failed. (The next idle close needs another idle timeout.)
      if (closed_idle && status.error_code() == grpc::StatusCode::UNAVAILABLE) continue;
      if (totals.batches_acked > acked_before) {
        failures = 0;  // progress was made: start the backoff afresh
        backoff = options.initial_backoff;
      }
      if (IsPermanent(status)) {
        fatal = wire::FromGrpcStatus(status);
        cv.notify_all();
        return;
      }
      ++failures;
      ++totals.reconnects;
      if (options.max_reconnects >= 0 && failures > options.max_reconnects) {
        fatal = absl::UnavailableError(absl::StrCat("gave up after ", failures,
                                                    " failed connections to ", connection.server,
                                                    "; last error: ", status.error_message(), " (",
                                                    unacked.size(), " batches unacknowledged)"));
        cv.notify_all();
        return;
      }
      if (options.on_retry) {
        RetryEvent event{wire::FromGrpcStatus(status), failures, backoff, unacked.size()};
        lock.unlock();
        options.on_retry(event);
        lock.lock();
      }
      // The whole backoff: cv is notified for every new batch, which must not cut it short (under
      // load that made it a reconnect storm against a down or full server).
      cv.wait_for(lock, backoff, [] { return false; });
      backoff = std::min(options.max_backoff, backoff * 2);
    }
  }

  int64_t totals_acked() {
    std::lock_guard lock(mu);
    return totals.batches_acked;
  }
};

GatewayStream::GatewayStream(Connection connection, GatewayOptions options)
    : state_(std::make_unique<State>()) {
  state_->connection = std::move(connection);
  state_->options = std::move(options);
  absl::StatusOr<std::shared_ptr<grpc::Channel>> channel = MakeChannel(state_->connection);
  if (!channel.ok()) {
    state_->fatal = channel.status();
    return;
  }
  state_->stub = v1::Ingest::NewStub(*channel);
  state_->worker = std::thread([s = state_.get()] { s->Run(); });
  if (state_->options.linger.count() > 0) {
    state_->linger = std::thread([s = state_.get()] { s->LingerLoop(); });
  }
}

GatewayStream::~GatewayStream() { Close().IgnoreError(); }

absl::Status GatewayStream::Add(const RangingSample& sample, int64_t tag) {
  std::unique_lock lock(state_->mu);
  if (!state_->fatal.ok()) return state_->fatal;
  if (state_->building.proto.samples_size() == 0) {
    state_->building_since = std::chrono::steady_clock::now();
    state_->cv.notify_all();  // the linger timer starts
  }
  v1::Sample* added = state_->building.proto.add_samples();
  wire::SampleToProto(sample, added);
  // A sample without a gateway time gets this client's time now, once: every resend of it then
  // carries the same time, so the server recognises it as a duplicate however late it comes
  // (without seq, the server's dedupe key of a sample depends on its time).
  if (added->time_ns() == 0) {
    added->set_time_ns(std::chrono::duration_cast<std::chrono::nanoseconds>(
                           std::chrono::system_clock::now().time_since_epoch())
                           .count());
  }
  state_->building.tags.push_back(tag);
  if (state_->building.proto.samples_size() >= state_->options.batch_size) state_->Seal(lock);
  return state_->fatal;
}

absl::Status GatewayStream::Flush() {
  std::unique_lock lock(state_->mu);
  state_->Seal(lock);
  state_->cv.wait(lock, [&] { return !state_->fatal.ok() || state_->unacked.empty(); });
  return state_->fatal;
}

absl::Status GatewayStream::Close() {
  absl::Status flushed = Flush();
  {
    std::lock_guard lock(state_->mu);
    state_->closing = true;
    if (!flushed.ok()) state_->unacked.clear();  // undeliverable: let the worker stop
    state_->cv.notify_all();
  }
  if (state_->worker.joinable()) state_->worker.join();
  if (state_->linger.joinable()) state_->linger.join();
  return flushed;
}

IngestTotals GatewayStream::totals() const {
  std::lock_guard lock(state_->mu);
  return state_->totals;
}

}  // namespace uwb::client
