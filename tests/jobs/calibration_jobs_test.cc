// Calibration jobs on their worker threads against a real store in a temporary folder, with no
// gRPC in between, so the TSan stage (deploy/sanitize.sh) runs them: jobs started from two
// threads while a third ingests all succeed; a job cancelled while queued or running ends
// cancelled; destroying the runner with jobs queued and running cancels them and joins.
#include "server/jobs/calibration_jobs.h"

#include <atomic>
#include <chrono>
#include <cstdio>
#include <memory>
#include <thread>

#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "tests/storage/test_util.h"
#include "tests/util/gate.h"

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

JobsOptions Workers(int n) {
  JobsOptions options;
  options.workers = n;
  return options;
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
  CalibrationJobs jobs(*store, Workers(2));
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

// The one worker is held at a gate once each of the first two jobs is running, so which job is
// queued and which running is known at every step, however fast the machine runs them.
TEST(CalibrationJobsTest, CancelledQueuedAndRunningJobsEndCancelled) {
  storage::test::TempDir dir;
  sim::Simulation jig;
  auto store = OpenWithJig(dir, &jig, 2000);
  const auto first_gate = std::make_shared<test::Gate>();
  const auto second_gate = std::make_shared<test::Gate>();
  const auto taken = std::make_shared<std::atomic<int>>(0);
  JobsOptions options = Workers(1);
  options.on_running = [=](int64_t) {
    const int k = ++*taken;
    if (k == 1) first_gate->Pass();
    if (k == 2) second_gate->Pass();
  };
  std::vector<int64_t> started;
  {
    test::OpenOnExit open_first(*first_gate), open_second(*second_gate);
    CalibrationJobs jobs(*store, options);
    for (int k = 0; k < 4; ++k) {
      auto job = jobs.Start(JigRequest(calibration::Method::kPaper, jig), "{}");
      ASSERT_TRUE(job.ok()) << job.status();
      started.push_back(job->id);
    }
    ASSERT_TRUE(first_gate->WaitArrived(1)) << "the worker never ran the first job";
    // The last waits behind three: cancelled before it ran.
    auto cancelled = jobs.Cancel(started.back());
    ASSERT_TRUE(cancelled.ok()) << cancelled.status();
    EXPECT_EQ(cancelled->status, calibration::JobStatus::kCancelled);
    EXPECT_EQ(jobs.Cancel(started.back()).status().code(), absl::StatusCode::kFailedPrecondition)
        << "a finished job cannot be cancelled again";
    // The first, running: the cancel is accepted, and the worker stops at its next check and
    // records it cancelled.
    auto running = jobs.Cancel(started.front());
    ASSERT_TRUE(running.ok()) << running.status();
    EXPECT_EQ(running->status, calibration::JobStatus::kRunning)
        << calibration::JobStatusName(running->status);
    first_gate->Open();
    EXPECT_EQ(WaitFinal(*store, started.front()).status, calibration::JobStatus::kCancelled);
    // The runner goes with the second job running (let go as it goes: it ends cancelled or
    // done) and the third queued.
    ASSERT_TRUE(second_gate->WaitArrived(1)) << "the worker never ran the second job";
    EXPECT_EQ(store->calibrations().GetJob(started[2])->status, calibration::JobStatus::kQueued);
    second_gate->Open();
  }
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
