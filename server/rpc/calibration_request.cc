#include "server/rpc/calibration_request.h"

#include "absl/strings/str_cat.h"
#include "server/wire/reference_spec.h"

namespace uwb::rpc {

absl::StatusOr<jobs::CalibrationRequest> RequestFromProto(const v1::StartCalibrationRequest& p) {
  jobs::CalibrationRequest r;
  absl::StatusOr<calibration::Method> method = calibration::ParseMethod(p.method());
  if (!method.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "method: '", p.method(), "' is not accepted; use none, rough, official, paper or best"));
  }
  r.method = *method;
  // Checked here, before a job exists: 'jig:0x10' or 'jig:2,jig:3' must not run as something
  // else. pairs:FILE passes, for BuildReference's reason (the client reads those files).
  if (!p.reference().empty()) {
    if (absl::Status s = wire::CheckReferenceSpec(p.reference(), true); !s.ok()) return s;
  }
  r.reference = p.reference();
  for (const v1::PairDistance& d : p.pairs()) r.pairs.push_back({d.a(), d.b(), d.distance_m()});
  r.selection.devices.assign(p.devices().begin(), p.devices().end());
  if (p.from_ns() != 0) r.selection.from_ns = p.from_ns();
  if (p.to_ns() != 0) r.selection.to_ns = p.to_ns();
  if (p.min_samples_per_pair() != 0) r.min_samples_per_pair = p.min_samples_per_pair();
  if (p.seed() != 0) r.seed = p.seed();
  return r;
}

}  // namespace uwb::rpc
