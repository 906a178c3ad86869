#include "server/ingest/ingest_policy.h"

#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "server/core/printable.h"
#include "server/core/sample_validation.h"

namespace uwb::ingest {

IngestPolicy::IngestPolicy(storage::FleetRegistry& fleet, PolicyOptions options,
                           std::function<int64_t()> now_ns)
    : fleet_(fleet), options_(options), now_ns_(std::move(now_ns)) {}

absl::Status IngestPolicy::CheckBatch(const std::string& gateway_id, uint64_t batch_seq,
                                      int sample_count) const {
  if (auto problem = DeviceIdProblem(gateway_id)) {
    return absl::InvalidArgumentError(absl::StrCat("batch ", batch_seq, ": gateway_id ", *problem));
  }
  if (sample_count > options_.max_samples_per_batch) {
    return absl::InvalidArgumentError(
        absl::StrCat("batch ", batch_seq, " holds ", sample_count, " samples; at most ",
                     options_.max_samples_per_batch, " per batch are accepted"));
  }
  return absl::OkStatus();
}

PreparedBatch IngestPolicy::Prepare(const std::string& gateway_id,
                                    std::vector<RangingSample> samples,
                                    const Sender& sender) const {
  PreparedBatch out;
  out.valid.gateway = gateway_id;
  auto reject_all = [&](const std::string& field, const std::string& reason) {
    for (size_t k = 0; k < samples.size(); ++k) {
      out.rejections.push_back({static_cast<uint32_t>(k), field, reason});
    }
    return out;
  };
  if (!sender.bound_gateway.empty() && sender.bound_gateway != gateway_id) {
    return reject_all(
        "gateway_id",
        absl::StrCat("the token of '", Printable(sender.name), "' may only send as gateway '",
                     Printable(sender.bound_gateway), "', not as '", Printable(gateway_id),
                     "' (its name in the token file); nothing of the batch is kept"));
  }
  std::set<std::string> unknown;
  if (options_.unknown_devices == UnknownDevicePolicy::kReject) {
    std::set<std::string> ids;
    for (const RangingSample& s : samples) ids.insert({s.initiator, s.responder});
    for (const std::string& id : ids) {
      if (!fleet_.GetDevice(id).ok()) unknown.insert(id);
    }
  }
  const int64_t now_ns = now_ns_();
  const int64_t max_time_ns = now_ns + options_.max_clock_ahead_ns;
  out.valid.samples.reserve(samples.size());
  for (size_t k = 0; k < samples.size(); ++k) {
    RangingSample& s = samples[k];
    s.gateway = gateway_id;
    std::optional<SampleProblem> problem = ValidateSample(s, options_.limits);
    if (!problem && s.time_ns && (*s.time_ns < options_.min_time_ns || *s.time_ns > max_time_ns)) {
      problem = SampleProblem{
          "time_ns", absl::StrCat(*s.time_ns,
                                  " ns is not a plausible gateway time; accepted are Unix ns from "
                                  "2000-01-01 to a day ahead of the server (",
                                  options_.min_time_ns, " to ", max_time_ns, "), or 0 for none")};
    }
    if (!problem) {
      for (const std::string* id : {&s.initiator, &s.responder}) {
        if (unknown.count(*id)) {
          problem = SampleProblem{id == &s.initiator ? "initiator" : "responder",
                                  absl::StrCat("device '", *id,
                                               "' is not registered; the server rejects unknown "
                                               "devices (uwbctl devices add)")};
          break;
        }
      }
    }
    if (problem) {
      out.rejections.push_back(
          {static_cast<uint32_t>(k), std::move(problem->field), std::move(problem->reason)});
      continue;
    }
    if (!s.time_ns) s.time_ns = now_ns;
    out.valid.samples.push_back(std::move(s));
  }
  return out;
}

}  // namespace uwb::ingest
