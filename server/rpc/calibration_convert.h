// Calibration records between the store / job runner and the wire (uwb.v1 calibration.proto).
// Pure functions; thread-safe.
#pragma once

#include "absl/status/statusor.h"
#include "server/jobs/calibration_jobs.h"
#include "storage/calibrations.h"
#include "uwb/v1/calibration.pb.h"

namespace uwb::rpc {

// INVALID_ARGUMENT naming the field for an unknown method or a bad window.
absl::StatusOr<jobs::CalibrationRequest> RequestFromProto(const v1::StartCalibrationRequest& p);

void JobToProto(const CalibrationJob& job, v1::CalibrationJob* out);
void ReportToProto(const calibration::CalibrationResult& result, v1::CalibrationReport* out);

}  // namespace uwb::rpc
