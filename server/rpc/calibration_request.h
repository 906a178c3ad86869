// A StartCalibrationRequest checked and turned into the job runner's request, before a job
// exists: a bad method or reference is refused at once, not run as something else. Pure;
// thread-safe.
#pragma once

#include "absl/status/statusor.h"
#include "server/jobs/calibration_jobs.h"
#include "uwb/v1/calibration.pb.h"

namespace uwb::rpc {

// INVALID_ARGUMENT naming the field for an unknown method or a bad reference.
absl::StatusOr<jobs::CalibrationRequest> RequestFromProto(const v1::StartCalibrationRequest& p);

}  // namespace uwb::rpc
