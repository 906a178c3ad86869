#include "server/wire/calibration_convert.h"

#include <cmath>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "server/core/antenna_delay.h"

namespace uwb::wire {
namespace {

constexpr char kMethodPrefix[] = "CALIBRATION_METHOD_";

v1::JobStatus StatusToProto(calibration::JobStatus s) {
  switch (s) {
    case calibration::JobStatus::kQueued:
      return v1::JOB_STATUS_QUEUED;
    case calibration::JobStatus::kRunning:
      return v1::JOB_STATUS_RUNNING;
    case calibration::JobStatus::kSucceeded:
      return v1::JOB_STATUS_SUCCEEDED;
    case calibration::JobStatus::kFailed:
      return v1::JOB_STATUS_FAILED;
    case calibration::JobStatus::kCancelled:
      return v1::JOB_STATUS_CANCELLED;
  }
  return v1::JOB_STATUS_UNSPECIFIED;
}

}  // namespace

v1::CalibrationMethod MethodToProto(calibration::Method method) {
  const google::protobuf::EnumValueDescriptor* value =
      v1::CalibrationMethod_descriptor()->FindValueByName(
          absl::StrCat(kMethodPrefix, absl::AsciiStrToUpper(calibration::MethodName(method))));
  return value == nullptr ? v1::CALIBRATION_METHOD_UNSPECIFIED
                          : static_cast<v1::CalibrationMethod>(value->number());
}

absl::StatusOr<calibration::Method> MethodFromProto(v1::CalibrationMethod method) {
  const google::protobuf::EnumValueDescriptor* value =
      v1::CalibrationMethod_descriptor()->FindValueByNumber(method);
  if (value != nullptr && method != v1::CALIBRATION_METHOD_UNSPECIFIED) {
    absl::StatusOr<calibration::Method> parsed = calibration::ParseMethod(
        absl::AsciiStrToLower(absl::StripPrefix(value->name(), kMethodPrefix)));
    if (parsed.ok()) return parsed;
  }
  std::vector<std::string> accepted;
  for (const calibration::MethodInfo& info : calibration::MethodTable()) {
    accepted.push_back(absl::StrCat(kMethodPrefix, absl::AsciiStrToUpper(info.name)));
  }
  return absl::InvalidArgumentError(
      absl::StrCat("method = ", value == nullptr ? std::to_string(method) : value->name(),
                   " is not accepted; expected one of ", absl::StrJoin(accepted, ", ")));
}

calibration::ReferenceSources ReferenceFromProto(const v1::Reference& proto) {
  calibration::ReferenceSources sources;
  if (proto.has_jig_distance_m()) sources.jig_distance_m = proto.jig_distance_m();
  sources.surveyed = proto.surveyed();
  for (const v1::PairDistance& p : proto.pairs()) {
    sources.pairs.push_back({p.a(), p.b(), p.distance_m()});
  }
  return sources;
}

void ReferenceToProto(const calibration::ReferenceSources& sources, v1::Reference* proto) {
  if (sources.jig_distance_m) proto->set_jig_distance_m(*sources.jig_distance_m);
  proto->set_surveyed(sources.surveyed);
  for (const calibration::PairDistance& p : sources.pairs) {
    v1::PairDistance* out = proto->add_pairs();
    out->set_a(p.a);
    out->set_b(p.b);
    out->set_distance_m(p.distance_m);
  }
}

void JobToProto(const calibration::CalibrationJob& job, v1::CalibrationJob* out) {
  out->set_job_id(job.id);
  out->set_method(MethodToProto(job.method));
  out->set_parameters(job.parameters);
  out->set_status(StatusToProto(job.status));
  out->set_progress_percent(100 * job.progress);
  if (!job.error.empty()) {
    const absl::Status error = calibration::ParseJobError(job.error);
    out->set_error_code(static_cast<int32_t>(error.code()));
    out->set_error(std::string(error.message()));
  }
  out->set_created_ns(job.created_ns);
  out->set_started_ns(job.started_ns.value_or(0));
  out->set_finished_ns(job.finished_ns.value_or(0));
  switch (job.verdict.level) {
    case calibration::VerdictLevel::kGood:
      out->set_verdict(v1::CALIBRATION_VERDICT_GOOD);
      break;
    case calibration::VerdictLevel::kSuspect:
      out->set_verdict(v1::CALIBRATION_VERDICT_SUSPECT);
      break;
    case calibration::VerdictLevel::kBad:
      out->set_verdict(v1::CALIBRATION_VERDICT_BAD);
      break;
    case calibration::VerdictLevel::kNotAssessed:
      break;  // UNSPECIFIED
  }
  for (const std::string& r : job.verdict.reasons) out->add_verdict_reasons(r);
}

void ReportToProto(const calibration::CalibrationResult& result, v1::CalibrationReport* out) {
  for (const calibration::DeviceDelay& d : result.devices) {
    v1::DeviceDelay* p = out->add_devices();
    p->set_id(d.id);
    p->set_delay_ticks(d.delay_ticks);
    p->set_delay_ns(d.delay_ns);
    if (!std::isnan(d.stderr_ticks)) p->set_stderr_ticks(d.stderr_ticks);
    p->set_tx_antenna_delay_ticks(AntennaDelayRegister(d.delay_ticks));
    p->set_rx_antenna_delay_ticks(AntennaDelayRegister(d.delay_ticks));
  }
  for (const calibration::PairReport& r : result.pairs) {
    v1::PairError* p = out->add_pairs();
    p->set_initiator(r.initiator);
    p->set_responder(r.responder);
    p->set_reference_m(r.reference_m);
    p->set_samples(r.samples);
    p->set_mean_error_before_m(r.mean_error_before_m);
    p->set_mean_error_after_m(r.mean_error_after_m);
    p->set_std_after_m(r.std_after_m);
    if (!std::isnan(r.median_error_after_m)) p->set_median_error_after_m(r.median_error_after_m);
    if (!std::isnan(r.robust_std_after_m)) p->set_robust_std_after_m(r.robust_std_after_m);
  }
  for (const calibration::ExcludedPair& e : result.excluded_pairs) {
    v1::ExcludedPair* p = out->add_excluded_pairs();
    p->set_initiator(e.initiator);
    p->set_responder(e.responder);
    p->set_samples(e.samples);
    p->set_reason(e.reason);
  }
  out->set_samples_used(result.samples_used);
  out->set_invalid_samples(result.invalid_samples);
  out->set_unreferenced_samples(result.unreferenced_samples);
  out->set_iterations(result.iterations);
  out->set_speed_of_light_mps(result.speed_of_light_mps);
}

calibration::CalibrationResult ReportFromProto(const v1::CalibrationJob& job) {
  const v1::CalibrationReport& report = job.report();
  calibration::CalibrationResult r;
  r.method = MethodFromProto(job.method()).value_or(calibration::Method::kNone);
  for (const v1::DeviceDelay& d : report.devices()) {
    r.devices.push_back({d.id(), d.delay_ticks(), d.delay_ns(),
                         d.has_stderr_ticks() ? d.stderr_ticks() : std::nan("")});
  }
  for (const v1::PairError& p : report.pairs()) {
    r.pairs.push_back({p.initiator(), p.responder(), p.reference_m(), p.samples(),
                       p.mean_error_before_m(), p.mean_error_after_m(), p.std_after_m(),
                       p.has_median_error_after_m() ? p.median_error_after_m() : std::nan(""),
                       p.has_robust_std_after_m() ? p.robust_std_after_m() : std::nan("")});
  }
  for (const v1::ExcludedPair& e : report.excluded_pairs()) {
    r.excluded_pairs.push_back({e.initiator(), e.responder(), e.samples(), e.reason()});
  }
  r.samples_used = report.samples_used();
  r.invalid_samples = report.invalid_samples();
  r.unreferenced_samples = report.unreferenced_samples();
  r.iterations = report.iterations();
  r.speed_of_light_mps = report.speed_of_light_mps();
  switch (job.verdict()) {
    case v1::CALIBRATION_VERDICT_GOOD:
      r.verdict.level = calibration::VerdictLevel::kGood;
      break;
    case v1::CALIBRATION_VERDICT_SUSPECT:
      r.verdict.level = calibration::VerdictLevel::kSuspect;
      break;
    case v1::CALIBRATION_VERDICT_BAD:
      r.verdict.level = calibration::VerdictLevel::kBad;
      break;
    default:
      r.verdict.level = calibration::VerdictLevel::kNotAssessed;
  }
  r.verdict.reasons.assign(job.verdict_reasons().begin(), job.verdict_reasons().end());
  return r;
}

}  // namespace uwb::wire
