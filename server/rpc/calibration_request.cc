#include "server/rpc/calibration_request.h"

#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"
#include "server/wire/calibration_convert.h"

namespace uwb::rpc {

absl::StatusOr<jobs::CalibrationRequest> RequestFromProto(const v1::StartCalibrationRequest& p) {
  jobs::CalibrationRequest r;
  UWB_ASSIGN_OR_RETURN(calibration::Method method, wire::MethodFromProto(p.method()));
  r.method = method;
  // Checked here, before a job exists: a bad distance or pair must not run as something else.
  r.reference = wire::ReferenceFromProto(p.reference());
  UWB_RETURN_IF_ERROR(calibration::ValidateReferenceSources(r.reference));
  r.selection.devices.assign(p.devices().begin(), p.devices().end());
  if (p.from_ns() != 0) r.selection.from_ns = p.from_ns();
  if (p.to_ns() != 0) r.selection.to_ns = p.to_ns();
  if (p.min_samples_per_pair() != 0) r.min_samples_per_pair = p.min_samples_per_pair();
  if (p.seed() != 0) r.seed = p.seed();
  return r;
}

}  // namespace uwb::rpc
