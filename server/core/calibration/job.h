// A calibration job's record (queued -> running -> succeeded | failed | cancelled), as the job
// runner (server/jobs) drives it, the store persists it and the API shows it. Plain values;
// thread-compatible.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/core/calibration/methods.h"
#include "server/core/calibration/result.h"

namespace uwb::calibration {

enum class JobStatus { kQueued, kRunning, kSucceeded, kFailed, kCancelled };
std::string JobStatusName(JobStatus status);  // "queued", "running", ...
absl::StatusOr<JobStatus> ParseJobStatus(const std::string& name);
bool IsTerminal(JobStatus status);  // succeeded, failed or cancelled

struct CalibrationJob {
  int64_t id = 0;
  Method method = Method::kBest;
  std::string parameters;  // opaque to the store (JSON text by convention)
  JobStatus status = JobStatus::kQueued;
  double progress = 0;  // [0, 1]
  std::string error;    // why it failed, empty otherwise
  int64_t created_ns = 0;
  std::optional<int64_t> started_ns;   // when it became running
  std::optional<int64_t> finished_ns;  // when it reached a terminal status
  // The quality verdict of a succeeded job's result (the result's own); kNotAssessed until it
  // succeeds, and for jobs stored before schema version 5.
  Verdict verdict{VerdictLevel::kNotAssessed, {}};
};

// "CODE: message" as stored in a failed job's error, and back.
std::string JobError(const absl::Status& status);
absl::Status ParseJobError(const std::string& error);

}  // namespace uwb::calibration
