// Calibration records between the store / job runner and the wire (uwb.v1 calibration.proto).
// Pure functions; thread-safe.
#pragma once

#include "absl/status/statusor.h"
#include "server/core/calibration/result.h"
#include "server/core/calibration_job.h"
#include "uwb/v1/calibration.pb.h"

namespace uwb::wire {

void JobToProto(const CalibrationJob& job, v1::CalibrationJob* out);
void ReportToProto(const calibration::CalibrationResult& result, v1::CalibrationReport* out);

}  // namespace uwb::wire
