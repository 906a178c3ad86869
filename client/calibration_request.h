// A calibration request from the words people type: uwbctl's `--method best --reference
// jig:2,surveyed,pairs:FILE.csv`. The text is parsed here, on the client (the server takes the
// typed method and Reference); pairs files are read with `read_file` (null: refused). Pure but
// for `read_file`; thread-safe.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "server/core/calibration/reference.h"
#include "uwb/v1/calibration.pb.h"

namespace uwb::client {

// INVALID_ARGUMENT naming the method word or the reference part, as ParseMethod and
// calibration::ParseReferenceSpec say; a read_file error passes through. Sets method and
// reference only.
absl::StatusOr<v1::StartCalibrationRequest> CalibrationRequestFromWords(
    const std::string& method, const std::string& reference,
    const calibration::ReadFileFn& read_file = nullptr);

}  // namespace uwb::client
