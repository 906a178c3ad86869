#include "client/calibration_request.h"

#include "server/core/status_macros.h"
#include "server/wire/calibration_convert.h"

namespace uwb::client {

absl::StatusOr<v1::StartCalibrationRequest> CalibrationRequestFromWords(
    const std::string& method, const std::string& reference,
    const calibration::ReadFileFn& read_file) {
  UWB_ASSIGN_OR_RETURN(calibration::Method parsed, calibration::ParseMethod(method));
  UWB_ASSIGN_OR_RETURN(calibration::ReferenceSources sources,
                       calibration::ParseReferenceSpec(reference, read_file));
  v1::StartCalibrationRequest request;
  request.set_method(wire::MethodToProto(parsed));
  wire::ReferenceToProto(sources, request.mutable_reference());
  return request;
}

}  // namespace uwb::client
