// Calibration jobs on their worker threads against a real store in a temporary folder, with no
// gRPC in between, so the TSan stage (deploy/sanitize.sh) runs them: jobs started from two
// threads while a third ingests all succeed; a job cancelled while queued or running ends
// cancelled; destroying the runner with jobs queued and running cancels them and joins.
#include "server/jobs/calibration_jobs.h"

#include <chrono>
#include <cstdio>
#include <thread>

#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "tests/storage/test_util.h"

namespace uwb::jobs {
namespace {

// The samples as one batch of `gateway` (the simulator names its own gateway in each sample).
storage::IngestBatch BatchOf(const std::string& gateway, std::vector<RangingSample> samples) {
  for (RangingSample& s : samples) s.gateway.clear();
  return {gateway, std::move(samples)};
}

std::unique_ptr<storage::Store> OpenWithJig(const storage::test::TempDir& dir, sim::Simulation* jig,
                                            int samples_per_pair = 60) {
  storage::StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = storage::Store::Open(options);
  EXPECT_TRUE(store.ok()) << store.status();
  sim::JigParams params;
  params.samples_per_pair = samples_per_pair;
  *jig = sim::SimulateJig(params, {}, {}, 3);
  auto written = (*store)->Write(BatchOf("gw-jig", jig->samples));
  EXPECT_TRUE(written.ok()) << written.status();
  return std::move(*store);
}

CalibrationRequest JigRequest(calibration::Method method, const sim::Simulation& jig) {
  CalibrationRequest request;
  request.method = method;
  request.reference.jig_distance_m = jig.truth.jig_distance_m;
  return request;
}

// Polls the stored job until it is final (the deadline only ends a hang).
calibration::CalibrationJob WaitFinal(storage::Store& store, int64_t id) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  for (;;) {
    absl::StatusOr<calibration::CalibrationJob> job = store.calibrations().GetJob(id);
    EXPECT_TRUE(job.ok()) << job.status();
    if (!job.ok() || calibration::IsTerminal(job->status) ||
        std::chrono::steady_clock::now() > deadline) {
      return job.value_or(calibration::CalibrationJob{});
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

TEST(CalibrationJobsTest, JobsStartedFromTwoThreadsWhileIngestGoesOnAllSucceed) {
  storage::test::TempDir dir;
  sim::Simulation jig;
  auto store = OpenWithJig(dir, &jig);
  CalibrationJobs jobs(*store, JobsOptions{2, 1});
  std::vector<int64_t> ids[2];
  auto start = [&](int k) {
    for (calibration::Method method :
         {calibration::Method::kBest, calibration::Method::kOfficial}) {
      absl::StatusOr<calibration::CalibrationJob> job = jobs.Start(JigRequest(method, jig), "{}");
      ASSERT_TRUE(job.ok()) << job.status();
      ids[k].push_back(job->id);
    }
  };
  std::thread ingest([&] {
    // More of the same jig from another gateway, committed while the jobs read.
    sim::JigParams more;
    more.samples_per_pair = 20;
    for (uint64_t seed = 10; seed < 14; ++seed) {
      EXPECT_TRUE(store
                      ->Write(BatchOf(absl::StrCat("gw-more-", seed),
                                      sim::SimulateJig(more, {}, {}, seed).samples))
                      .ok());
    }
  });
  std::thread a(start, 0), b(start, 1);
  a.join();
  b.join();
  ingest.join();
  for (const auto& list : ids) {
    for (int64_t id : list) {
      const calibration::CalibrationJob job = WaitFinal(*store, id);
      EXPECT_EQ(job.status, calibration::JobStatus::kSucceeded)
          << "job " << id << ": " << job.error;
      EXPECT_EQ(job.progress, 1) << "job " << id;
      auto result = store->calibrations().GetResult(id);
      ASSERT_TRUE(result.ok()) << result.status();
      EXPECT_EQ(result->devices.size(), jig.truth.devices.size()) << "job " << id;
    }
  }
}

// Enough samples that a paper-method job (a swarm search per pair) runs for a while.
TEST(CalibrationJobsTest, CancelledQueuedAndRunningJobsEndCancelled) {
  storage::test::TempDir dir;
  sim::Simulation jig;
  auto store = OpenWithJig(dir, &jig, 8000);  // one job: ~100 ms
  std::vector<int64_t> started;
  {
    CalibrationJobs jobs(*store, JobsOptions{1, 1});  // one worker: the later ones queue
    for (int k = 0; k < 4; ++k) {
      auto job = jobs.Start(JigRequest(calibration::Method::kPaper, jig), "{}");
      ASSERT_TRUE(job.ok()) << job.status();
      started.push_back(job->id);
    }
    // The last waits behind three: cancelled before it ran.
    auto cancelled = jobs.Cancel(started.back());
    ASSERT_TRUE(cancelled.ok()) << cancelled.status();
    EXPECT_EQ(cancelled->status, calibration::JobStatus::kCancelled);
    EXPECT_EQ(jobs.Cancel(started.back()).status().code(), absl::StatusCode::kFailedPrecondition)
        << "a finished job cannot be cancelled again";
    // The first, once running: its worker stops at the next pair and records it cancelled.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (store->calibrations().GetJob(started.front())->status ==
               calibration::JobStatus::kQueued &&
           std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    ASSERT_EQ(store->calibrations().GetJob(started.front())->status,
              calibration::JobStatus::kRunning);
    ASSERT_TRUE(jobs.Cancel(started.front()).ok());
    EXPECT_EQ(WaitFinal(*store, started.front()).status, calibration::JobStatus::kCancelled);
  }  // the runner goes with job 2 running or queued and job 3 queued
  for (int64_t id : started) {
    const calibration::CalibrationJob job = WaitFinal(*store, id);
    EXPECT_TRUE(calibration::IsTerminal(job.status))
        << "job " << id << " left " << calibration::JobStatusName(job.status);
  }
  const calibration::CalibrationJob second = WaitFinal(*store, started[1]);
  std::printf("second job: %s after %.0f ms\n", calibration::JobStatusName(second.status).c_str(),
              second.started_ns ? (*second.finished_ns - *second.started_ns) * 1e-6 : 0.0);
}

}  // namespace
}  // namespace uwb::jobs
