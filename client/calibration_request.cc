#include "client/calibration_request.h"

#include "server/wire/calibration_convert.h"

namespace uwb::client {

absl::StatusOr<v1::StartCalibrationRequest> CalibrationRequestFromWords(
    const std::string& method, const std::string& reference,
    const calibration::ReadFileFn& read_file) {
  absl::StatusOr<calibration::Method> parsed = calibration::ParseMethod(method);
  if (!parsed.ok()) return parsed.status();
  absl::StatusOr<calibration::ReferenceSources> sources =
      calibration::ParseReferenceSpec(reference, read_file);
  if (!sources.ok()) return sources.status();
  v1::StartCalibrationRequest request;
  request.set_method(wire::MethodToProto(*parsed));
  wire::ReferenceToProto(*sources, request.mutable_reference());
  return request;
}

}  // namespace uwb::client
