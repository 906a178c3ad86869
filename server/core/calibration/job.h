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
  // Quality verdict of a succeeded job: "good", "suspect", "bad"; "" when not assessed (jobs
  // stored before schema version 5, or not succeeded). One reason per line.
  std::string verdict;
  std::vector<std::string> verdict_reasons;
};

// "CODE: message" as stored in a failed job's error, and back.
std::string JobError(const absl::Status& status);
absl::Status ParseJobError(const std::string& error);

}  // namespace uwb::calibration
