// Calibration records between the store / job runner and the wire (uwb.v1 calibration.proto).
// Pure functions; thread-safe.
#pragma once

#include "absl/status/statusor.h"
#include "server/core/calibration/job.h"
#include "server/core/calibration/reference.h"
#include "server/core/calibration/result.h"
#include "uwb/v1/calibration.pb.h"

namespace uwb::wire {

// By name: CALIBRATION_METHOD_<NAME> is the method of MethodTable() named <name>, so neither
// side keeps a list (wire_tests checks they agree). INVALID_ARGUMENT for UNSPECIFIED or a value
// this server does not know, listing the accepted ones.
v1::CalibrationMethod MethodToProto(calibration::Method method);
absl::StatusOr<calibration::Method> MethodFromProto(v1::CalibrationMethod method);

// Field for field; validation is calibration::ValidateReferenceSources's.
calibration::ReferenceSources ReferenceFromProto(const v1::Reference& proto);
void ReferenceToProto(const calibration::ReferenceSources& sources, v1::Reference* proto);

void JobToProto(const calibration::CalibrationJob& job, v1::CalibrationJob* out);
void ReportToProto(const calibration::CalibrationResult& result, v1::CalibrationReport* out);
// The inverse, for clients: the job's method and verdict and its report in the engine's types,
// so the tables and CSV come from one formatter. An unknown method reads as kNone.
calibration::CalibrationResult ReportFromProto(const v1::CalibrationJob& job);

}  // namespace uwb::wire
