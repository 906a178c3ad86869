// Calibration jobs (queued -> running -> succeeded | failed | cancelled), their results (per
// device total delays with standard errors, per pair residual tables) and the single active
// calibration that positioning and gateways use. Writes go through the writer thread, each in
// one transaction; reads use pooled reader connections. Thread-safe.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/core/calibration_job.h"

namespace uwb::storage {

namespace internal {
struct StoreContext;
}

struct DeviceDelayEstimate {
  std::string device;
  double delay_ticks = 0;      // total delay T_d = T_tx + T_rx
  double std_error_ticks = 0;  // NaN when the method has none (none, rough)
  bool resolved = true;        // false: not observable (e.g. bipartite pair graph)
  // Field-wise equality where two NaN standard errors are equal (both "none").
  friend bool operator==(const DeviceDelayEstimate& a, const DeviceDelayEstimate& b) {
    const bool same_error =
        a.std_error_ticks == b.std_error_ticks ||
        (a.std_error_ticks != a.std_error_ticks && b.std_error_ticks != b.std_error_ticks);
    return a.device == b.device && a.delay_ticks == b.delay_ticks && same_error &&
           a.resolved == b.resolved;
  }
};

struct PairResidual {
  std::string initiator, responder;
  double reference_distance_m = 0;
  int64_t samples = 0;
  double mean_error_before_m = 0;  // uncalibrated range minus reference
  double mean_error_after_m = 0;   // with the solved delays
  double std_m = 0;
  friend bool operator==(const PairResidual&, const PairResidual&) = default;
};

struct CalibrationResult {
  int64_t job_id = 0;
  std::vector<DeviceDelayEstimate> delays;  // by device id
  std::vector<PairResidual> pairs;          // by (initiator, responder)
  std::string verdict;                      // stored with the job (CalibrationJob::verdict)
  std::vector<std::string> verdict_reasons;
  friend bool operator==(const CalibrationResult&, const CalibrationResult&) = default;
};

struct ActiveCalibration {
  int64_t job_id = 0;
  int64_t activated_ns = 0;
};

class CalibrationStore {
 public:
  explicit CalibrationStore(internal::StoreContext* context) : context_(context) {}

  // A new job in status queued. INVALID_ARGUMENT for an empty method.
  absl::StatusOr<CalibrationJob> CreateJob(const std::string& method,
                                           const std::string& parameters);
  // Moves a job forward: queued -> running | failed | cancelled, running -> failed | cancelled
  // (succeeded only through Complete, so a succeeded job always has a result). Stamps
  // started/finished times; `error` is required for failed. FAILED_PRECONDITION for any other
  // transition (a terminal job never changes), NOT_FOUND for an unknown id.
  absl::StatusOr<CalibrationJob> SetStatus(int64_t job_id, JobStatus status,
                                           const std::string& error = "");
  // Running jobs only; progress in [0, 1].
  absl::Status SetProgress(int64_t job_id, double progress);
  // Stores the result and marks the job succeeded in one transaction (job must be running).
  absl::StatusOr<CalibrationJob> Complete(const CalibrationResult& result);

  absl::StatusOr<CalibrationJob> GetJob(int64_t job_id);  // NOT_FOUND
  // Newest first; `limit` <= 0 means all.
  absl::StatusOr<std::vector<CalibrationJob>> ListJobs(int limit = 0);
  absl::StatusOr<CalibrationResult> GetResult(int64_t job_id);  // NOT_FOUND without a result

  // Only a succeeded job can be active (FAILED_PRECONDITION otherwise).
  absl::Status SetActive(int64_t job_id);
  absl::StatusOr<std::optional<ActiveCalibration>> GetActive();

 private:
  internal::StoreContext* context_;
};

}  // namespace uwb::storage
