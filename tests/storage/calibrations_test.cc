// Calibration jobs, their state machine, results and the active calibration.
#include "storage/calibrations.h"

#include <cmath>
#include <limits>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;

class StorageCalibrationsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    StoreOptions options;
    options.path = dir_.File("uwb.db");
    options.now_ns = [this] { return now_ns_++; };
    auto store = Store::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = std::move(*store);
  }
  CalibrationStore& calibrations() { return store_->calibrations(); }
  TempDir dir_;
  std::atomic<int64_t> now_ns_{100};
  std::unique_ptr<Store> store_;
};

CalibrationResult SampleResult(int64_t job_id) {
  CalibrationResult r;
  r.job_id = job_id;
  r.delays = {{"A0", 32871.25, 0.5, true}, {"T0", 32890.0, 1.5, false}};
  r.pairs = {{"A0", "T0", 2.0, 900, 154.1, 0.0012, 0.023}};
  return r;
}

TEST_F(StorageCalibrationsTest, JobLifecycleToActive) {
  auto job = calibrations().CreateJob("ads_jig", R"({"distance_m": 2})");
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->status, JobStatus::kQueued);
  EXPECT_FALSE(job->started_ns.has_value());

  EXPECT_EQ(calibrations().SetProgress(job->id, 0.5).code(), absl::StatusCode::kFailedPrecondition);
  auto running = calibrations().SetStatus(job->id, JobStatus::kRunning);
  ASSERT_TRUE(running.ok()) << running.status();
  ASSERT_TRUE(running->started_ns.has_value());
  ASSERT_TRUE(calibrations().SetProgress(job->id, 0.5).ok());
  EXPECT_EQ(calibrations().GetJob(job->id)->progress, 0.5);
  EXPECT_EQ(calibrations().SetProgress(job->id, 1.5).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(calibrations().GetResult(job->id).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(calibrations().SetActive(job->id).code(), absl::StatusCode::kFailedPrecondition);

  auto done = calibrations().Complete(SampleResult(job->id));
  ASSERT_TRUE(done.ok()) << done.status();
  EXPECT_EQ(done->status, JobStatus::kSucceeded);
  EXPECT_EQ(done->progress, 1.0);
  ASSERT_TRUE(done->finished_ns.has_value());
  EXPECT_GE(*done->finished_ns, *running->started_ns);

  auto result = calibrations().GetResult(job->id);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(*result, SampleResult(job->id));

  EXPECT_FALSE(calibrations().GetActive()->has_value());
  ASSERT_TRUE(calibrations().SetActive(job->id).ok());
  auto active = calibrations().GetActive();
  ASSERT_TRUE(active.ok() && active->has_value());
  EXPECT_EQ((*active)->job_id, job->id);
}

TEST_F(StorageCalibrationsTest, TerminalJobsNeverChange) {
  auto job = calibrations().CreateJob("ads_site", "{}");
  ASSERT_TRUE(job.ok());
  EXPECT_EQ(calibrations().SetStatus(job->id, JobStatus::kFailed).status().code(),
            absl::StatusCode::kInvalidArgument)
      << "failed needs an error message";
  auto failed = calibrations().SetStatus(job->id, JobStatus::kFailed, "pair graph is bipartite");
  ASSERT_TRUE(failed.ok()) << failed.status();
  EXPECT_EQ(failed->error, "pair graph is bipartite");
  EXPECT_TRUE(failed->finished_ns.has_value());
  auto again = calibrations().SetStatus(job->id, JobStatus::kRunning);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(again.status().message(), HasSubstr("from failed to running"));
  EXPECT_EQ(calibrations().Complete(SampleResult(job->id)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  // Nothing of the refused result was stored.
  EXPECT_EQ(calibrations().GetResult(job->id).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(calibrations().SetStatus(job->id + 100, JobStatus::kRunning).status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(StorageCalibrationsTest, SucceededOnlyThroughComplete) {
  auto job = calibrations().CreateJob("ads_jig", "{}");
  ASSERT_TRUE(calibrations().SetStatus(job->id, JobStatus::kRunning).ok());
  EXPECT_EQ(calibrations().SetStatus(job->id, JobStatus::kSucceeded).status().code(),
            absl::StatusCode::kFailedPrecondition);
  CalibrationResult bad = SampleResult(job->id);
  bad.delays[0].std_error_ticks = -1;
  EXPECT_EQ(calibrations().Complete(bad).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(calibrations().GetJob(job->id)->status, JobStatus::kRunning);
  auto cancelled = calibrations().SetStatus(job->id, JobStatus::kCancelled);
  ASSERT_TRUE(cancelled.ok());
  EXPECT_EQ(cancelled->status, JobStatus::kCancelled);
}

TEST_F(StorageCalibrationsTest, MissingStandardErrorReadsBackAsNaN) {
  auto job = calibrations().CreateJob("rough", "{}");
  ASSERT_TRUE(calibrations().SetStatus(job->id, JobStatus::kRunning).ok());
  CalibrationResult result = SampleResult(job->id);
  result.delays[0].std_error_ticks = std::numeric_limits<double>::quiet_NaN();
  ASSERT_TRUE(calibrations().Complete(result).ok());
  auto back = calibrations().GetResult(job->id);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(std::isnan(back->delays[0].std_error_ticks));
  EXPECT_EQ(*back, result);
  result.delays[0].std_error_ticks = std::numeric_limits<double>::infinity();
  result.job_id = calibrations().CreateJob("rough", "{}")->id;
  ASSERT_TRUE(calibrations().SetStatus(result.job_id, JobStatus::kRunning).ok());
  EXPECT_EQ(calibrations().Complete(result).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(StorageCalibrationsTest, ListJobsNewestFirst) {
  for (int k = 0; k < 5; ++k)
    ASSERT_TRUE(calibrations().CreateJob("m" + std::to_string(k), "").ok());
  auto jobs = calibrations().ListJobs(3);
  ASSERT_TRUE(jobs.ok());
  ASSERT_EQ(jobs->size(), 3u);
  EXPECT_EQ((*jobs)[0].method, "m4");
  EXPECT_EQ((*jobs)[2].method, "m2");
  EXPECT_EQ(calibrations().ListJobs()->size(), 5u);
  EXPECT_EQ(calibrations().CreateJob("", "").status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace uwb::storage
