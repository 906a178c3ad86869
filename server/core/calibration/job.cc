#include "server/core/calibration/job.h"

#include "absl/strings/str_cat.h"

namespace uwb::calibration {

std::string JobStatusName(JobStatus status) {
  switch (status) {
    case JobStatus::kQueued:
      return "queued";
    case JobStatus::kRunning:
      return "running";
    case JobStatus::kSucceeded:
      return "succeeded";
    case JobStatus::kFailed:
      return "failed";
    case JobStatus::kCancelled:
      return "cancelled";
  }
  return "unknown";
}

absl::StatusOr<JobStatus> ParseJobStatus(const std::string& name) {
  for (JobStatus s : {JobStatus::kQueued, JobStatus::kRunning, JobStatus::kSucceeded,
                      JobStatus::kFailed, JobStatus::kCancelled}) {
    if (JobStatusName(s) == name) return s;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("job status = '", name,
                   "' is not accepted; expected queued, running, succeeded, failed or cancelled"));
}

bool IsTerminal(JobStatus status) {
  return status == JobStatus::kSucceeded || status == JobStatus::kFailed ||
         status == JobStatus::kCancelled;
}

std::string JobError(const absl::Status& status) {
  return absl::StrCat(absl::StatusCodeToString(status.code()), ": ", status.message());
}

absl::Status ParseJobError(const std::string& error) {
  const size_t colon = error.find(": ");
  if (colon != std::string::npos) {
    const std::string code = error.substr(0, colon);
    for (int c = 1; c <= 16; ++c) {
      const auto candidate = static_cast<absl::StatusCode>(c);
      if (absl::StatusCodeToString(candidate) == code) {
        return absl::Status(candidate, error.substr(colon + 2));
      }
    }
  }
  return absl::UnknownError(error);
}

}  // namespace uwb::calibration
