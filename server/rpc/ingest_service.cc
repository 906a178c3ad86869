#include "server/rpc/ingest_service.h"

#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <set>
#include <thread>

#include "absl/strings/str_cat.h"
#include "server/core/sample_validation.h"
#include "server/rpc/sample_convert.h"
#include "server/rpc/status.h"
#include "server/util/log.h"

namespace uwb::rpc {
namespace {

// One batch between being read and being acknowledged.
struct PendingAck {
  v1::BatchAck ack;
  bool done = false;
  absl::Status error;  // the commit failed: the stream ends with it, the gateway resends
};

// The batches of one stream in the order they were read; the ack writer drains the front.
class AckQueue {
 public:
  void Push(std::shared_ptr<PendingAck> p) {
    std::lock_guard lock(mu_);
    queue_.push_back(std::move(p));
  }
  void Complete(PendingAck& p, absl::StatusOr<storage::IngestResult> result) {
    std::lock_guard lock(mu_);
    if (result.ok()) {
      p.ack.set_accepted(static_cast<uint32_t>(result->inserted));
      p.ack.set_duplicates(static_cast<uint32_t>(result->duplicates));
    } else {
      p.error = result.status();
    }
    p.done = true;
    cv_.notify_all();
  }
  void WaitForRoom(size_t max_in_flight) {
    std::unique_lock lock(mu_);
    cv_.wait(lock, [&] { return queue_.size() < max_in_flight; });
  }
  void CloseReading() {
    std::lock_guard lock(mu_);
    reading_done_ = true;
    cv_.notify_all();
  }
  // The next committed batch in order, or nullptr once reading is over and all are out.
  std::shared_ptr<PendingAck> PopCompleted() {
    std::unique_lock lock(mu_);
    cv_.wait(lock, [&] {
      return (!queue_.empty() && queue_.front()->done) || (reading_done_ && queue_.empty());
    });
    if (queue_.empty()) return nullptr;
    std::shared_ptr<PendingAck> p = std::move(queue_.front());
    queue_.pop_front();
    cv_.notify_all();  // room for the reader
    return p;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::shared_ptr<PendingAck>> queue_;
  bool reading_done_ = false;
};

absl::Status CheckBatch(const v1::SampleBatch& batch, int max_samples) {
  if (auto problem = DeviceIdProblem(batch.gateway_id())) {
    return absl::InvalidArgumentError(
        absl::StrCat("batch ", batch.batch_seq(), ": gateway_id ", *problem));
  }
  if (batch.samples_size() > max_samples) {
    return absl::InvalidArgumentError(absl::StrCat("batch ", batch.batch_seq(), " holds ",
                                                   batch.samples_size(), " samples; at most ",
                                                   max_samples, " per batch are accepted"));
  }
  return absl::OkStatus();
}

}  // namespace

grpc::Status IngestService::StreamSamples(
    grpc::ServerContext* context, grpc::ServerReaderWriter<v1::BatchAck, v1::SampleBatch>* stream) {
  absl::StatusOr<Principal> who = auth_.Authorize(*context, {Role::kGateway, Role::kOperator});
  if (!who.ok()) return ToGrpcStatus(who.status());

  AckQueue acks;
  absl::Status write_error;
  int64_t batches = 0, accepted = 0, duplicates = 0, rejected = 0;
  std::thread writer([&] {
    bool broken = false;
    while (std::shared_ptr<PendingAck> p = acks.PopCompleted()) {
      if (broken) continue;
      if (!p->error.ok()) {
        write_error = absl::UnavailableError(absl::StrCat("batch ", p->ack.batch_seq(),
                                                          " was not committed (",
                                                          p->error.message(), "); resend it"));
        broken = true;
      } else if (!stream->Write(p->ack)) {
        broken = true;  // the gateway left; it resends what it did not see acknowledged
      } else {
        ++batches;
        accepted += p->ack.accepted();
        duplicates += p->ack.duplicates();
        rejected += p->ack.rejected();
      }
    }
  });

  absl::Status fatal;
  std::string gateway;
  v1::SampleBatch batch;
  while (true) {
    acks.WaitForRoom(static_cast<size_t>(options_.max_in_flight));
    if (!stream->Read(&batch)) break;
    if (fatal = CheckBatch(batch, options_.max_samples_per_batch); !fatal.ok()) break;
    gateway = batch.gateway_id();

    auto pending = std::make_shared<PendingAck>();
    pending->ack.set_gateway_id(batch.gateway_id());
    pending->ack.set_batch_seq(batch.batch_seq());
    storage::IngestBatch valid;
    valid.gateway = batch.gateway_id();
    valid.samples.reserve(batch.samples_size());
    const int64_t received_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                    std::chrono::system_clock::now().time_since_epoch())
                                    .count();
    std::set<std::string> unknown;
    if (options_.unknown_devices == UnknownDevicePolicy::kReject) {
      std::set<std::string> ids;
      for (const v1::Sample& s : batch.samples()) ids.insert({s.initiator(), s.responder()});
      for (const std::string& id : ids) {
        if (!store_.fleet().GetDevice(id).ok()) unknown.insert(id);
      }
    }
    for (int k = 0; k < batch.samples_size(); ++k) {
      RangingSample s = SampleFromProto(batch.samples(k), batch.gateway_id());
      // A sample without a gateway time gets the server's receive time, so that the store and
      // live positioning see the same time.
      if (!s.time_ns) s.time_ns = received_ns;
      std::optional<SampleProblem> problem = ValidateSample(s, options_.limits);
      if (!problem && !unknown.empty()) {
        for (const std::string* id : {&s.initiator, &s.responder}) {
          if (unknown.count(*id)) {
            problem = SampleProblem{id == &s.initiator ? "initiator" : "responder",
                                    absl::StrCat("device '", *id,
                                                 "' is not registered; the server rejects "
                                                 "unknown devices (uwbctl devices add)")};
            break;
          }
        }
      }
      if (problem) {
        v1::SampleRejection* r = pending->ack.add_rejections();
        r->set_index(static_cast<uint32_t>(k));
        r->set_field(problem->field);
        r->set_reason(problem->reason);
        continue;
      }
      valid.samples.push_back(std::move(s));
    }
    pending->ack.set_rejected(static_cast<uint32_t>(pending->ack.rejections_size()));
    acks.Push(pending);
    if (valid.samples.empty()) {
      acks.Complete(*pending, storage::IngestResult{});
      continue;
    }
    // Live positions from what was committed; a resend (duplicates) was seen before.
    std::shared_ptr<std::vector<RangingSample>> for_tracker;
    if (tracker_ != nullptr) {
      for_tracker = std::make_shared<std::vector<RangingSample>>(valid.samples);
    }
    absl::Status submitted =
        store_.Submit(std::move(valid), [&acks, pending, tracker = tracker_, for_tracker](
                                            absl::StatusOr<storage::IngestResult> result) {
          if (tracker != nullptr && result.ok() && result->duplicates == 0) {
            tracker->Offer(std::move(*for_tracker));
          }
          acks.Complete(*pending, std::move(result));
        });
    if (!submitted.ok()) acks.Complete(*pending, submitted);
  }
  acks.CloseReading();
  writer.join();

  Log(fatal.ok() && write_error.ok() ? LogLevel::kInfo : LogLevel::kWarning, "ingest.stream_end",
      {{"gateway", gateway},
       {"by", who->name},
       {"peer", context->peer()},
       {"batches_acked", batches},
       {"accepted", accepted},
       {"duplicates", duplicates},
       {"rejected", rejected},
       {"error", std::string(fatal.ok() ? write_error.message() : fatal.message())}});
  if (!fatal.ok()) return ToGrpcStatus(fatal);
  return ToGrpcStatus(write_error);
}

}  // namespace uwb::rpc
