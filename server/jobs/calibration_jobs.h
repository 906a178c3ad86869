// Calibration jobs: Start() records a queued job and returns at once; worker threads load the
// samples from the store, run the calibration engine and store the result, while ingest goes
// on. Jobs report progress to the store and can be cancelled. Jobs a previous server process
// left queued or running are marked failed at start-up. Thread-safe.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "absl/status/statusor.h"
#include "server/core/calibration/calibration.h"
#include "server/core/calibration/reference.h"
#include "server/jobs/dataset_feed.h"
#include "storage/store.h"

namespace uwb::jobs {

struct CalibrationRequest {
  calibration::Method method = calibration::Method::kBest;
  calibration::ReferenceSources reference;
  SampleSelection selection;
  int64_t min_samples_per_pair = 20;
  uint64_t seed = 1;
};

struct JobsOptions {
  int workers = 1;         // jobs running at once
  int engine_threads = 1;  // threads of the `paper` method's per-pair searches
  // Called on the worker once a job is stored as running, before it reads its samples. A test
  // holds the worker here, so that the job stays running and the jobs behind it queued for as
  // long as the test needs, however fast the machine; the server leaves it empty.
  std::function<void(int64_t job_id)> on_running;
};

class CalibrationJobs {
 public:
  CalibrationJobs(storage::Store& store, JobsOptions options);
  ~CalibrationJobs();  // cancels running jobs and waits for the workers

  // Checks the request (INVALID_ARGUMENT / FAILED_PRECONDITION for what can be known without
  // reading samples) and queues it. `parameters` is stored with the job as given.
  absl::StatusOr<calibration::CalibrationJob> Start(const CalibrationRequest& request,
                                                    const std::string& parameters);
  // Queued or running -> cancelled. FAILED_PRECONDITION once finished.
  absl::StatusOr<calibration::CalibrationJob> Cancel(int64_t job_id);

 private:
  struct Pending {
    int64_t job_id;
    CalibrationRequest request;
    calibration::Reference reference;
  };
  void WorkLoop();
  void Run(Pending& job);
  absl::StatusOr<calibration::Reference> BuildReference(const CalibrationRequest& request);

  storage::Store& store_;
  const JobsOptions options_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Pending> queue_;
  std::map<int64_t, std::shared_ptr<std::atomic<bool>>> cancel_flags_;  // queued and running
  bool stopping_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace uwb::jobs
