// Calibration jobs (queued -> running -> succeeded | failed | cancelled), their results (per
// device total delays with standard errors, per pair residual tables) and the single active
// calibration that positioning and gateways use. Writes go through the writer thread, each in
// one transaction; reads use pooled reader connections. Thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <limits>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/core/calibration/job.h"
#include "server/core/calibration/result.h"

namespace uwb::storage {

namespace internal {
struct StoreContext;
}

struct ActiveCalibration {
  int64_t job_id = 0;
  int64_t activated_ns = 0;
};

class CalibrationStore {
 public:
  explicit CalibrationStore(internal::StoreContext* context) : context_(context) {}

  // A new job in status queued.
  absl::StatusOr<calibration::CalibrationJob> CreateJob(calibration::Method method,
                                                        const std::string& parameters);
  // Moves a job forward: queued -> running | failed | cancelled, running -> failed | cancelled
  // (succeeded only through Complete, so a succeeded job always has a result). Stamps
  // started/finished times; `error` is required for failed. FAILED_PRECONDITION for any other
  // transition (a terminal job never changes), NOT_FOUND for an unknown id.
  absl::StatusOr<calibration::CalibrationJob> SetStatus(int64_t job_id,
                                                        calibration::JobStatus status,
                                                        const std::string& error = "");
  // Running jobs only; progress in [0, 1].
  absl::Status SetProgress(int64_t job_id, double progress);
  // Stores the result (everything but `method`, which is the job's) and marks the job succeeded
  // in one transaction (job must be running). INVALID_ARGUMENT naming the value for an empty id,
  // a non-finite number or a multi-line verdict reason.
  absl::StatusOr<calibration::CalibrationJob> Complete(
      int64_t job_id, const calibration::CalibrationResult& result);

  absl::StatusOr<calibration::CalibrationJob> GetJob(int64_t job_id);  // NOT_FOUND
  // Newest first; `limit` <= 0 means all.
  // Only jobs with an id below `before_id` (where the previous page ended), newest first.
  absl::StatusOr<std::vector<calibration::CalibrationJob>> ListJobs(
      int limit = 0, int64_t before_id = std::numeric_limits<int64_t>::max());
  // NOT_FOUND without a result. Jobs stored before schema 9 have no excluded pairs, counts or
  // robust pair statistics (0 and NaN), and a verdict kNotAssessed before schema 5.
  absl::StatusOr<calibration::CalibrationResult> GetResult(int64_t job_id);

  // Only a succeeded job can be active (FAILED_PRECONDITION otherwise).
  absl::Status SetActive(int64_t job_id);
  absl::StatusOr<std::optional<ActiveCalibration>> GetActive();

  // A count of job writes through this store (created, status, progress, result), and a wait on
  // it: watchers of a job read it again when it changed, not on a timer. Returns the count once
  // it differs from `seen`, or after `timeout` (writes by another process sharing the file are
  // not counted: a watcher also reads at its timeout).
  uint64_t job_changes() const;
  uint64_t WaitForJobChange(uint64_t seen, std::chrono::milliseconds timeout) const;

 private:
  void JobChanged();

  internal::StoreContext* context_;
  mutable std::mutex change_mu_;
  mutable std::condition_variable change_cv_;
  uint64_t job_changes_ = 0;  // guarded by change_mu_
};

}  // namespace uwb::storage
