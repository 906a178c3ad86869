// The Calibration gRPC service: thin handlers over the job runner and the store's results.
// Start/Cancel/Activate need `operator`; reads `operator` or `viewer`; GetDeviceConfig also
// `gateway` (gateways program the registers). Thread-safe.
#pragma once

#include <atomic>

#include "server/edge/auth.h"
#include "server/edge/stream_limits.h"
#include "server/jobs/calibration_jobs.h"
#include "server/live/position_tracker.h"
#include "storage/store.h"
#include "uwb/v1/calibration.grpc.pb.h"

namespace uwb::rpc {

class CalibrationService final : public v1::Calibration::Service {
 public:
  // `tracker` (may be null) is told when the active calibration changes. Every WatchJob holds a
  // slot of `limits` while open.
  CalibrationService(storage::Store& store, jobs::CalibrationJobs& jobs,
                     const edge::Authorizer& auth, edge::StreamLimits& limits,
                     live::PositionTracker* tracker = nullptr)
      : store_(store), jobs_(jobs), auth_(auth), limits_(limits), tracker_(tracker) {}

  grpc::Status StartCalibration(grpc::ServerContext* context,
                                const v1::StartCalibrationRequest* request,
                                v1::CalibrationJob* response) override;
  grpc::Status GetJob(grpc::ServerContext* context, const v1::GetJobRequest* request,
                      v1::CalibrationJob* response) override;
  grpc::Status ListJobs(grpc::ServerContext* context, const v1::ListJobsRequest* request,
                        v1::ListJobsResponse* response) override;
  grpc::Status WatchJob(grpc::ServerContext* context, const v1::WatchJobRequest* request,
                        grpc::ServerWriter<v1::CalibrationJob>* writer) override;
  grpc::Status CancelJob(grpc::ServerContext* context, const v1::CancelJobRequest* request,
                         v1::CalibrationJob* response) override;
  grpc::Status ActivateCalibration(grpc::ServerContext* context,
                                   const v1::ActivateCalibrationRequest* request,
                                   v1::ActivateCalibrationResponse* response) override;
  grpc::Status GetDeviceConfig(grpc::ServerContext* context,
                               const v1::GetDeviceConfigRequest* request,
                               v1::GetDeviceConfigResponse* response) override;

  // Server shutdown: open job watches end with UNAVAILABLE now instead of holding the server
  // until their job ends or the grace runs out.
  void StopWatches() { stopping_ = true; }

 private:
  // The job as the API shows it: with its report once succeeded, `active` filled in.
  absl::Status DescribeJob(int64_t job_id, bool with_report, v1::CalibrationJob* out);

  storage::Store& store_;
  jobs::CalibrationJobs& jobs_;
  const edge::Authorizer& auth_;
  edge::StreamLimits& limits_;
  live::PositionTracker* tracker_;
  std::atomic<bool> stopping_{false};
};

}  // namespace uwb::rpc
