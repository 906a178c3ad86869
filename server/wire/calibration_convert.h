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
// The inverse, for clients: the job's method and verdict and its report in the engine's types,
// so the tables and CSV come from one formatter. An unknown method reads as kNone.
calibration::CalibrationResult ReportFromProto(const v1::CalibrationJob& job);

}  // namespace uwb::wire
