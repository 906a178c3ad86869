#include "server/rpc/ingest_service.h"

#include <algorithm>
#include <deque>
#include <optional>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "grpcpp/support/proto_buffer_reader.h"
#include "server/core/printable.h"
#include "server/util/log.h"
#include "server/wire/sample_convert.h"
#include "server/wire/status.h"

namespace uwb::rpc {
namespace {

using Clock = std::chrono::steady_clock;

int64_t UnixNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

// One gateway stream. Reactions (reads, writes, commits, the sweeper) only change state under
// `mu_`; Pump() then starts the next read or write or finishes the call, outside the lock,
// because gRPC may run a reaction inline at the end of a Start*/Finish call. The object lives
// until gRPC is done with it and every store callback has run (shared ownership).
class IngestStream final : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>,
                           public std::enable_shared_from_this<IngestStream> {
 public:
  IngestStream(IngestService& service, grpc::CallbackServerContext* context, edge::Principal who,
               edge::StreamLimits::Slot slot)
      : service_(service), context_(context), who_(std::move(who)), slot_(std::move(slot)) {
    if (who_.role == edge::Role::kGateway && who_.named) sender_.bound_gateway = who_.name;
    sender_.name = who_.name;
  }

  void Start(std::shared_ptr<IngestStream> self) {
    self_ = std::move(self);
    Pump();
  }

  void OnReadDone(bool ok) override {
    std::optional<Submission> submission;
    {
      std::lock_guard lock(mu_);
      reading_ = false;
      last_read_ = Clock::now();
      if (!ok) {
        read_closed_ = true;  // the gateway half-closed, or the call ended
      } else {
        ++messages_read_;
        submission = HandleMessage();
      }
    }
    if (submission) Submit(std::move(*submission));
    Pump();
  }

  void OnWriteDone(bool ok) override {
    {
      std::lock_guard lock(mu_);
      writing_ = false;
      if (!ok) EndLocked(absl::CancelledError("the gateway left"), /*now=*/true);
    }
    Pump();
  }

  void OnCancel() override {
    {
      std::lock_guard lock(mu_);
      EndLocked(absl::CancelledError("the call was cancelled"), /*now=*/true);
    }
    Pump();
  }

  void OnDone() override {
    std::shared_ptr<IngestStream> keep = std::move(self_);  // may be the last owner
    LogEnd();
  }

  // Ends the stream once what is committed is acknowledged (drain, idle).
  void End(absl::Status status) {
    {
      std::lock_guard lock(mu_);
      EndLocked(std::move(status), /*now=*/false);
    }
    Pump();
  }

  // Closes the stream if no batch arrived for `idle` and nothing awaits its commit.
  void ExpireIfIdle(Clock::time_point now, std::chrono::milliseconds idle) {
    {
      std::lock_guard lock(mu_);
      if (!pending_.empty() || now - last_read_ < idle) return;
      if (end_.ok()) idle_end_ = true;
      EndLocked(absl::UnavailableError(
                    absl::StrCat("no batch for ", static_cast<double>(idle.count()) / 1000,
                                 " s: the server closes idle streams "
                                 "(--stream-idle-timeout-s); reconnect when there is data")),
                /*now=*/false);
    }
    Pump();
  }

 private:
  struct Pending {
    v1::BatchAck ack;
    int64_t samples = 0;  // counted against max_in_flight_samples until acknowledged
    bool done = false;
    absl::Status error;  // the commit failed
  };
  struct Submission {
    storage::IngestBatch batch;
    std::shared_ptr<Pending> pending;
    std::shared_ptr<std::vector<RangingSample>> for_tracker;
  };

  // Parses and checks the message in read_buf_; returns its valid samples for the store (the
  // stream is parked until the store has queued them). Caller holds mu_.
  std::optional<Submission> HandleMessage() {
    v1::SampleBatch batch;
    const size_t bytes = read_buf_.Length();
    grpc::Status parsed =
        grpc::SerializationTraits<v1::SampleBatch>::Deserialize(&read_buf_, &batch);
    if (!parsed.ok()) {
      EndLocked(absl::InvalidArgumentError(absl::StrCat(
                    "message ", messages_read_, " of the stream (", bytes,
                    " bytes) is not a uwb.v1.SampleBatch: it does not parse as that protobuf "
                    "message (or holds a string that is not UTF-8); the stream ends")),
                /*now=*/false);
      return std::nullopt;
    }
    if (absl::Status check = service_.policy_.CheckBatch(batch.gateway_id(), batch.batch_seq(),
                                                         batch.samples_size());
        !check.ok()) {
      EndLocked(std::move(check), /*now=*/false);
      return std::nullopt;
    }
    if (gateway_.empty()) {  // one line per stream, at its first batch (when its name is known)
      Log(LogLevel::kInfo, "ingest.stream_start",
          {{"gateway", batch.gateway_id()}, {"by", who_.name}, {"peer", context_->peer()}});
    }
    gateway_ = batch.gateway_id();
    Log(LogLevel::kDebug, "ingest.batch",
        {{"gateway", batch.gateway_id()},
         {"batch", static_cast<int64_t>(batch.batch_seq())},
         {"samples", batch.samples_size()},
         {"bytes", static_cast<int64_t>(bytes)}});
    std::vector<RangingSample> samples;
    samples.reserve(static_cast<size_t>(batch.samples_size()));
    for (const v1::Sample& s : batch.samples())
      samples.push_back(wire::SampleFromProto(s, gateway_));
    ingest::PreparedBatch prepared =
        service_.policy_.Prepare(gateway_, std::move(samples), sender_);

    auto pending = std::make_shared<Pending>();
    pending->ack.set_gateway_id(gateway_);
    pending->ack.set_batch_seq(batch.batch_seq());
    pending->ack.set_rejected(static_cast<uint32_t>(prepared.rejections.size()));
    for (ingest::Rejection& r : prepared.rejections) {
      v1::SampleRejection* out = pending->ack.add_rejections();
      out->set_index(r.index);
      out->set_field(std::move(r.field));
      out->set_reason(std::move(r.reason));
    }
    pending->samples = std::max(1, batch.samples_size());
    in_flight_samples_ += pending->samples;
    pending_.push_back(pending);
    if (prepared.valid.samples.empty()) {
      pending->done = true;
      return std::nullopt;
    }
    Submission submission{std::move(prepared.valid), std::move(pending), nullptr};
    // Live positions from what was committed; a resend (duplicates) was seen before.
    if (service_.tracker_ != nullptr) {
      submission.for_tracker =
          std::make_shared<std::vector<RangingSample>>(submission.batch.samples);
    }
    parked_ = true;  // until the store has queued it: a full store queue pauses reading
    return submission;
  }

  // Hands a batch to the store without blocking; called without mu_, because the store may
  // report it queued inline.
  void Submit(Submission submission) {
    std::weak_ptr<IngestStream> weak = weak_from_this();
    absl::Status submitted = service_.store_.SubmitWhenRoom(
        std::move(submission.batch),
        [self = shared_from_this(), pending = submission.pending,
         for_tracker = submission.for_tracker](absl::StatusOr<storage::IngestResult> result) {
          self->OnCommitted(*pending, std::move(result), for_tracker);
        },
        [weak] {
          if (auto stream = weak.lock()) stream->OnQueued();
        });
    if (!submitted.ok()) {  // nothing queued (the store is closing): the gateway resends it
      std::lock_guard lock(mu_);
      parked_ = false;
      submission.pending->done = true;
      submission.pending->error = submitted;
    }
  }

  // The store queued the batch (inline in Submit, or later on the writer thread): read on.
  void OnQueued() {
    {
      std::lock_guard lock(mu_);
      parked_ = false;
    }
    Pump();
  }

  void OnCommitted(Pending& pending, absl::StatusOr<storage::IngestResult> result,
                   const std::shared_ptr<std::vector<RangingSample>>& for_tracker) {
    if (result.ok() && result->duplicates == 0 && service_.tracker_ != nullptr) {
      service_.tracker_->Offer(std::move(*for_tracker));
    }
    {
      std::lock_guard lock(mu_);
      pending.done = true;
      if (result.ok()) {
        pending.ack.set_accepted(static_cast<uint32_t>(result->inserted));
        pending.ack.set_duplicates(static_cast<uint32_t>(result->duplicates));
        pending.ack.set_reused_seq(static_cast<uint32_t>(result->reused_seq));
      } else {
        pending.error = result.status();
      }
    }
    Pump();
  }

  // Caller holds mu_. `now`: finish without waiting for the batches still being committed
  // (they are not acknowledged; the gateway resends them).
  void EndLocked(absl::Status status, bool now) {
    if (end_.ok()) end_ = std::move(status);
    end_now_ = end_now_ || now;
  }

  // Starts whatever the state allows: the next ack, the next read, or the end of the call.
  void Pump() {
    enum class Action { kNone, kWrite, kRead, kFinish };
    for (;;) {
      Action action = Action::kNone;
      grpc::Status finish_status;
      {
        std::lock_guard lock(mu_);
        if (finished_) return;
        // Acks in order; the first batch that failed to commit ends the stream.
        if (!writing_ && !end_now_ && !pending_.empty() && pending_.front()->done) {
          std::shared_ptr<Pending> front = std::move(pending_.front());
          pending_.pop_front();
          in_flight_samples_ -= front->samples;
          if (!front->error.ok()) {
            EndLocked(absl::UnavailableError(absl::StrCat(
                          "batch ", front->ack.batch_seq(), " of gateway '", Printable(gateway_),
                          "' was not committed (", Printable(std::string(front->error.message())),
                          "); the server did not keep it: resend it and every later batch")),
                      /*now=*/true);
            commit_failed_ = true;
          } else {
            // The buffer of the previous ack must be released first: serializing into a buffer
            // that still holds one aborts (gRPC asserts an empty buffer for larger messages).
            write_buf_.Clear();
            bool own = false;
            grpc::SerializationTraits<v1::BatchAck>::Serialize(front->ack, &write_buf_, &own);
            writing_ = true;
            Count(front->ack);
            action = Action::kWrite;
          }
        }
        if (action == Action::kNone && !writing_ &&
            (end_now_ || (!end_.ok() && pending_.empty()) || (read_closed_ && pending_.empty()))) {
          finished_ = true;
          finish_status = wire::ToGrpcStatus(end_);
          if (idle_end_) context_->AddTrailingMetadata(wire::kStreamEndKey, wire::kStreamEndIdle);
          action = Action::kFinish;
        }
        if (action == Action::kNone && end_.ok() && !read_closed_ && !reading_ && !parked_ &&
            in_flight_samples_ < service_.options_.max_in_flight_samples) {
          reading_ = true;
          action = Action::kRead;
        }
      }
      switch (action) {
        case Action::kNone:
          return;
        case Action::kWrite:
          StartWrite(&write_buf_);
          break;
        case Action::kRead:
          StartRead(&read_buf_);
          return;  // nothing else can change until the read completes
        case Action::kFinish:
          Finish(finish_status);
          return;
      }
    }
  }

  void Count(const v1::BatchAck& ack) {
    ++batches_acked_;
    accepted_ += ack.accepted();
    duplicates_ += ack.duplicates();
    rejected_ += ack.rejected();
    service_.counters_.Add(gateway_, ack.accepted(), ack.duplicates(), ack.rejected());
    if (ack.reused_seq() > 0 && reused_seq_ == 0) {
      Log(LogLevel::kWarning, "ingest.seq_reused",
          {{"gateway", gateway_},
           {"batch", static_cast<int64_t>(ack.batch_seq())},
           {"samples", static_cast<int64_t>(ack.reused_seq())},
           {"meaning",
            "this gateway reuses seqs of other stored exchanges (restarted numbering "
            "or two logs under one name); they are stored as new samples"}});
    }
    reused_seq_ += ack.reused_seq();
  }

  void LogEnd() {
    std::lock_guard lock(mu_);
    // A stream that stored nothing of what it sent (all rejected, or all resends) is worth a
    // look too: a misconfigured gateway, or one replaying an old log.
    const int64_t sent = accepted_ + duplicates_ + rejected_;
    const bool nothing_new = sent > 0 && accepted_ == 0;
    const bool trouble = commit_failed_ ||
                         (!end_.ok() && !absl::IsCancelled(end_) && !absl::IsUnavailable(end_)) ||
                         reused_seq_ > 0 || nothing_new;
    Log(trouble ? LogLevel::kWarning : LogLevel::kInfo, "ingest.stream_end",
        {{"gateway", gateway_},
         {"by", who_.name},
         {"peer", context_->peer()},
         {"batches_acked", batches_acked_},
         {"accepted", accepted_},
         {"duplicates", duplicates_},
         {"reused_seq", reused_seq_},
         {"rejected", rejected_},
         {"error", std::string(end_.message())},
         {"note", !nothing_new          ? ""
                  : rejected_ == sent   ? "every sample was rejected"
                  : duplicates_ == sent ? "every sample was a duplicate (a resent log?)"
                                        : "no sample was new (rejected or duplicates)"}});
  }

  IngestService& service_;
  grpc::CallbackServerContext* const context_;
  const edge::Principal who_;
  ingest::Sender sender_;
  edge::StreamLimits::Slot slot_;
  std::shared_ptr<IngestStream> self_;  // gRPC's reference, dropped in OnDone

  std::mutex mu_;
  std::deque<std::shared_ptr<Pending>> pending_;  // read, not yet acknowledged, in order
  int64_t in_flight_samples_ = 0;                 // of pending_
  grpc::ByteBuffer read_buf_;
  grpc::ByteBuffer write_buf_;
  bool reading_ = false;
  bool writing_ = false;
  bool parked_ = false;  // the last batch waits for room in the store's queue
  bool read_closed_ = false;
  bool finished_ = false;
  bool commit_failed_ = false;
  bool end_now_ = false;
  bool idle_end_ = false;  // end_ is the idle close: the trailing metadata says so
  absl::Status end_;       // once set, nothing more is read; the call ends with it
  Clock::time_point last_read_ = Clock::now();
  std::string gateway_;
  int64_t messages_read_ = 0, batches_acked_ = 0, accepted_ = 0, duplicates_ = 0, rejected_ = 0,
          reused_seq_ = 0;
};

IngestService::IngestService(storage::Store& store, const edge::Authorizer& auth,
                             edge::StreamLimits& limits, IngestOptions options,
                             live::PositionTracker* tracker)
    : store_(store),
      auth_(auth),
      limits_(limits),
      options_(options),
      policy_(store.fleet(), options.policy, UnixNowNs),
      tracker_(tracker) {
  if (options_.idle_timeout.count() > 0) {
    sweeper_ = std::thread([this] {
      std::unique_lock lock(mu_);
      const auto period = std::max(std::chrono::milliseconds(50), options_.idle_timeout / 4);
      while (!cv_.wait_for(lock, period, [this] { return stopping_; })) {
        lock.unlock();
        SweepIdle();
        lock.lock();
      }
    });
  }
}

IngestService::~IngestService() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (sweeper_.joinable()) sweeper_.join();
}

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* IngestService::StreamSamples(
    grpc::CallbackServerContext* context) {
  // A reactor that only finishes, for calls refused before they start.
  class Refusal final : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
   public:
    explicit Refusal(const absl::Status& status) { Finish(wire::ToGrpcStatus(status)); }
    void OnDone() override { delete this; }
  };
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return new Refusal(who.status());
  absl::StatusOr<edge::StreamLimits::Slot> slot = limits_.Acquire(
      who->role, edge::StreamClient(*who, auth_.enabled(), context->peer()), "this ingest stream");
  if (!slot.ok()) return new Refusal(slot.status());
  {
    std::lock_guard lock(mu_);
    if (draining_) {
      return new Refusal(absl::UnavailableError("the server is shutting down; try again later"));
    }
  }
  auto stream = std::make_shared<IngestStream>(*this, context, *who, std::move(*slot));
  {
    std::lock_guard lock(mu_);
    streams_.push_back(stream);
  }
  stream->Start(stream);
  return stream.get();
}

void IngestService::Drain() {
  std::vector<std::shared_ptr<IngestStream>> live;
  {
    std::lock_guard lock(mu_);
    draining_ = true;
    for (const std::weak_ptr<IngestStream>& weak : streams_) {
      if (auto stream = weak.lock()) live.push_back(std::move(stream));
    }
  }
  for (const auto& stream : live) {
    stream->End(absl::UnavailableError(
        "the server is shutting down; resend unacknowledged batches when it is back"));
  }
}

void IngestService::SweepIdle() {
  std::vector<std::shared_ptr<IngestStream>> live;
  {
    std::lock_guard lock(mu_);
    std::vector<std::weak_ptr<IngestStream>> kept;
    for (std::weak_ptr<IngestStream>& weak : streams_) {
      if (auto stream = weak.lock()) {
        live.push_back(std::move(stream));
        kept.push_back(std::move(weak));
      }
    }
    streams_ = std::move(kept);
  }
  const Clock::time_point now = Clock::now();
  for (const auto& stream : live) stream->ExpireIfIdle(now, options_.idle_timeout);
}

}  // namespace uwb::rpc
