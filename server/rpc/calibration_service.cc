#include "server/rpc/calibration_service.h"

#include <chrono>
#include <limits>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "server/core/antenna_delay.h"
#include "server/core/status_macros.h"
#include "server/rpc/paging.h"
#include "server/util/log.h"
#include "server/wire/calibration_convert.h"
#include "server/wire/status.h"

namespace uwb::rpc {
namespace {}  // namespace

absl::Status CalibrationService::DescribeJob(int64_t job_id, bool with_report,
                                             v1::CalibrationJob* out) {
  UWB_ASSIGN_OR_RETURN(calibration::CalibrationJob job, store_.calibrations().GetJob(job_id));
  out->Clear();
  wire::JobToProto(job, out);
  UWB_ASSIGN_OR_RETURN(std::optional<storage::ActiveCalibration> active,
                       store_.calibrations().GetActive());
  out->set_active(active.has_value() && (active)->job_id == job_id);
  if (with_report && job.status == calibration::JobStatus::kSucceeded) {
    UWB_ASSIGN_OR_RETURN(calibration::CalibrationResult result,
                         store_.calibrations().GetResult(job_id));
    wire::ReportToProto(result, out->mutable_report());
  }
  return absl::OkStatus();
}

grpc::Status CalibrationService::StartCalibration(grpc::ServerContext* context,
                                                  const v1::StartCalibrationRequest* request,
                                                  v1::CalibrationJob* response) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<jobs::CalibrationRequest> parsed = RequestFromProto(*request);
  if (!parsed.ok()) return wire::ToGrpcStatus(parsed.status());
  std::string parameters;
  google::protobuf::util::JsonPrintOptions json;
  json.preserve_proto_field_names = true;
  if (auto printed = google::protobuf::util::MessageToJsonString(*request, &parameters, json);
      !printed.ok()) {
    // The job runs from the parsed request; only its record of the parameters is missing.
    Log(LogLevel::kWarning, "calibration.parameters_unprintable",
        {{"by", who->name}, {"error", std::string(printed.message())}});
  }
  absl::StatusOr<calibration::CalibrationJob> job = jobs_.Start(*parsed, parameters);
  if (!job.ok()) return wire::ToGrpcStatus(job.status());
  Log(LogLevel::kInfo, "calibration.started", {{"job", job->id}, {"by", who->name}});
  wire::JobToProto(*job, response);
  return grpc::Status::OK;
}

grpc::Status CalibrationService::GetJob(grpc::ServerContext* context,
                                        const v1::GetJobRequest* request,
                                        v1::CalibrationJob* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  return wire::ToGrpcStatus(DescribeJob(request->job_id(), true, response));
}

grpc::Status CalibrationService::ListJobs(grpc::ServerContext* context,
                                          const v1::ListJobsRequest* request,
                                          v1::ListJobsResponse* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<int64_t> limit = PageLimit(request->limit(), kMaxJobPage);
  if (!limit.ok()) return wire::ToGrpcStatus(limit.status());
  absl::StatusOr<std::optional<std::pair<int64_t, int64_t>>> after =
      ParsePairPageToken(PageKind::kJobs, request->page_token());
  if (!after.ok()) return wire::ToGrpcStatus(after.status());
  // One more than the page: whether older jobs follow.
  absl::StatusOr<std::vector<calibration::CalibrationJob>> jobs = store_.calibrations().ListJobs(
      static_cast<int>(*limit + 1), *after ? (*after)->first : std::numeric_limits<int64_t>::max());
  if (!jobs.ok()) return wire::ToGrpcStatus(jobs.status());
  if (static_cast<int64_t>(jobs->size()) > *limit) {
    jobs->resize(static_cast<size_t>(*limit));
    response->set_next_page_token(PairPageToken(PageKind::kJobs, jobs->back().id, 0));
  }
  absl::StatusOr<std::optional<storage::ActiveCalibration>> active =
      store_.calibrations().GetActive();
  if (!active.ok()) return wire::ToGrpcStatus(active.status());
  for (const calibration::CalibrationJob& job : *jobs) {
    v1::CalibrationJob* out = response->add_jobs();
    wire::JobToProto(job, out);
    out->set_active(active->has_value() && (*active)->job_id == job.id);
  }
  return grpc::Status::OK;
}

grpc::Status CalibrationService::WatchJob(grpc::ServerContext* context,
                                          const v1::WatchJobRequest* request,
                                          grpc::ServerWriter<v1::CalibrationJob>* writer) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<edge::StreamLimits::Slot> slot = limits_.Acquire(
      who->role, edge::StreamClient(*who, auth_.enabled(), context->peer()), "this job watch");
  if (!slot.ok()) return wire::ToGrpcStatus(slot.status());
  v1::CalibrationJob last, now;
  bool first = true;
  uint64_t changes = store_.calibrations().job_changes();
  // Reads the job again when the store says a job changed (or every 250 ms: a watcher that
  // went away, a shutdown, or a job run by another process sharing the database).
  while (!context->IsCancelled()) {
    if (stopping_) {
      return grpc::Status(grpc::StatusCode::UNAVAILABLE,
                          "the server is shutting down; watch the job again when it is back");
    }
    if (auto s = DescribeJob(request->job_id(), true, &now); !s.ok()) return wire::ToGrpcStatus(s);
    if (first || !google::protobuf::util::MessageDifferencer::Equals(now, last)) {
      if (!writer->Write(now)) return grpc::Status::OK;
      last = now;
      first = false;
    }
    const v1::JobStatus s = now.status();
    if (s == v1::JOB_STATUS_SUCCEEDED || s == v1::JOB_STATUS_FAILED ||
        s == v1::JOB_STATUS_CANCELLED) {
      return grpc::Status::OK;
    }
    changes = store_.calibrations().WaitForJobChange(changes, std::chrono::milliseconds(250));
  }
  return grpc::Status(grpc::StatusCode::CANCELLED, "the watcher went away");
}

grpc::Status CalibrationService::CancelJob(grpc::ServerContext* context,
                                           const v1::CancelJobRequest* request,
                                           v1::CalibrationJob* response) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<calibration::CalibrationJob> job = jobs_.Cancel(request->job_id());
  if (!job.ok()) return wire::ToGrpcStatus(job.status());
  Log(LogLevel::kInfo, "calibration.cancel", {{"job", job->id}, {"by", who->name}});
  wire::JobToProto(*job, response);
  return grpc::Status::OK;
}

grpc::Status CalibrationService::ActivateCalibration(grpc::ServerContext* context,
                                                     const v1::ActivateCalibrationRequest* request,
                                                     v1::ActivateCalibrationResponse* response) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<calibration::CalibrationJob> job = store_.calibrations().GetJob(request->job_id());
  if (!job.ok()) return wire::ToGrpcStatus(job.status());
  if (job->verdict.level == calibration::VerdictLevel::kBad) {
    if (!request->force()) {
      return grpc::Status(
          grpc::StatusCode::FAILED_PRECONDITION,
          absl::StrCat("calibration job ", job->id,
                       " has verdict bad: ", absl::StrJoin(job->verdict.reasons, "; "),
                       ". Check the reference and the data, or activate anyway with force "
                       "(uwbctl calibration activate ",
                       job->id, " --force)"));
    }
    Log(LogLevel::kWarning, "calibration.activated_bad",
        {{"job", job->id},
         {"by", who->name},
         {"reasons", absl::StrJoin(job->verdict.reasons, "; ")}});
  }
  if (auto s = store_.calibrations().SetActive(request->job_id()); !s.ok())
    return wire::ToGrpcStatus(s);
  if (tracker_ != nullptr) tracker_->Invalidate();
  absl::StatusOr<std::optional<storage::ActiveCalibration>> active =
      store_.calibrations().GetActive();
  if (!active.ok()) return wire::ToGrpcStatus(active.status());
  response->set_job_id(request->job_id());
  if (active->has_value()) response->set_activated_ns((*active)->activated_ns);
  Log(LogLevel::kInfo, "calibration.activated", {{"job", request->job_id()}, {"by", who->name}});
  return grpc::Status::OK;
}

grpc::Status CalibrationService::GetDeviceConfig(grpc::ServerContext* context,
                                                 const v1::GetDeviceConfigRequest* request,
                                                 v1::GetDeviceConfigResponse* response) {
  auto who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  int64_t job_id = request->job_id();
  if (job_id == 0) {
    absl::StatusOr<std::optional<storage::ActiveCalibration>> active =
        store_.calibrations().GetActive();
    if (!active.ok()) return wire::ToGrpcStatus(active.status());
    if (!active->has_value()) {
      return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                          "no calibration is active; run one and `uwbctl calibration activate ID`");
    }
    job_id = (*active)->job_id;
  }
  absl::StatusOr<calibration::CalibrationResult> result = store_.calibrations().GetResult(job_id);
  if (!result.ok()) return wire::ToGrpcStatus(result.status());
  const std::set<std::string> wanted(request->devices().begin(), request->devices().end());
  std::set<std::string> found;
  response->set_job_id(job_id);
  for (const calibration::DeviceDelay& d : result->devices) {
    if (!wanted.empty() && !wanted.count(d.id)) continue;
    found.insert(d.id);
    v1::DeviceConfig* c = response->add_devices();
    c->set_id(d.id);
    c->set_tx_antenna_delay_ticks(AntennaDelayRegister(d.delay_ticks));
    c->set_rx_antenna_delay_ticks(AntennaDelayRegister(d.delay_ticks));
    c->set_delay_ticks(d.delay_ticks);
  }
  for (const std::string& id : wanted) {
    if (!found.count(id)) {
      return grpc::Status(grpc::StatusCode::NOT_FOUND,
                          absl::StrCat("device '", id, "' has no delay in calibration ", job_id));
    }
  }
  return grpc::Status::OK;
}

}  // namespace uwb::rpc
