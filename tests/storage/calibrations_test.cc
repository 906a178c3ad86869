// Calibration jobs, their state machine, results and the active calibration.
#include "storage/calibrations.h"

#include <cmath>
#include <limits>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/core/dw1000_time.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::TempDir;
using ::testing::HasSubstr;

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

using calibration::Method;

// Every field of a result set, so the round trip shows each one kept. The method is the job's.
calibration::CalibrationResult SampleResult(Method method) {
  calibration::CalibrationResult r;
  r.method = method;
  r.devices = {{"A0", 32871.25, TicksToSeconds(32871.25) * 1e9, 0.5},
               {"T0", 32890.0, TicksToSeconds(32890.0) * 1e9, 1.5}};
  r.pairs = {{"A0", "T0", 2.0, 900, 154.1, 0.0012, 0.023, 0.0009, 0.021}};
  r.excluded_pairs = {{"A0", "T1", 7, "7 usable samples, fewer than min_samples_per_pair 20"}};
  r.samples_used = 900;
  r.invalid_samples = 3;
  r.unreferenced_samples = 11;
  r.iterations = 17;
  r.speed_of_light_mps = 299702547;
  r.verdict = {calibration::VerdictLevel::kSuspect, {"pair A0->T0: noisy", "second reason"}};
  return r;
}

TEST_F(StorageCalibrationsTest, JobLifecycleToActive) {
  auto job = calibrations().CreateJob(Method::kPaper, R"({"distance_m": 2})");
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->status, calibration::JobStatus::kQueued);
  EXPECT_FALSE(job->started_ns.has_value());

  EXPECT_EQ(calibrations().SetProgress(job->id, 0.5).code(), absl::StatusCode::kFailedPrecondition);
  auto running = calibrations().SetStatus(job->id, calibration::JobStatus::kRunning);
  ASSERT_TRUE(running.ok()) << running.status();
  ASSERT_TRUE(running->started_ns.has_value());
  ASSERT_TRUE(calibrations().SetProgress(job->id, 0.5).ok());
  EXPECT_EQ(calibrations().GetJob(job->id)->progress, 0.5);
  EXPECT_EQ(calibrations().SetProgress(job->id, 1.5).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(calibrations().GetResult(job->id).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(calibrations().SetActive(job->id).code(), absl::StatusCode::kFailedPrecondition);

  auto done = calibrations().Complete(job->id, SampleResult(Method::kPaper));
  ASSERT_TRUE(done.ok()) << done.status();
  EXPECT_EQ(done->status, calibration::JobStatus::kSucceeded);
  EXPECT_EQ(done->progress, 1.0);
  ASSERT_TRUE(done->finished_ns.has_value());
  EXPECT_GE(*done->finished_ns, *running->started_ns);

  auto result = calibrations().GetResult(job->id);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(*result, SampleResult(Method::kPaper));
  EXPECT_EQ(done->verdict, SampleResult(Method::kPaper).verdict);

  EXPECT_FALSE(calibrations().GetActive()->has_value());
  ASSERT_TRUE(calibrations().SetActive(job->id).ok());
  auto active = calibrations().GetActive();
  ASSERT_TRUE(active.ok() && active->has_value());
  EXPECT_EQ((*active)->job_id, job->id);
}

TEST_F(StorageCalibrationsTest, TerminalJobsNeverChange) {
  auto job = calibrations().CreateJob(Method::kBest, "{}");
  ASSERT_TRUE(job.ok());
  EXPECT_EQ(calibrations().SetStatus(job->id, calibration::JobStatus::kFailed).status().code(),
            absl::StatusCode::kInvalidArgument)
      << "failed needs an error message";
  auto failed =
      calibrations().SetStatus(job->id, calibration::JobStatus::kFailed, "pair graph is bipartite");
  ASSERT_TRUE(failed.ok()) << failed.status();
  EXPECT_EQ(failed->error, "pair graph is bipartite");
  EXPECT_TRUE(failed->finished_ns.has_value());
  auto again = calibrations().SetStatus(job->id, calibration::JobStatus::kRunning);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(again.status().message(), HasSubstr("from failed to running"));
  EXPECT_EQ(calibrations().Complete(job->id, SampleResult(Method::kBest)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  // Nothing of the refused result was stored.
  EXPECT_EQ(calibrations().GetResult(job->id).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(
      calibrations().SetStatus(job->id + 100, calibration::JobStatus::kRunning).status().code(),
      absl::StatusCode::kNotFound);
}

TEST_F(StorageCalibrationsTest, SucceededOnlyThroughComplete) {
  auto job = calibrations().CreateJob(Method::kPaper, "{}");
  ASSERT_TRUE(calibrations().SetStatus(job->id, calibration::JobStatus::kRunning).ok());
  EXPECT_EQ(calibrations().SetStatus(job->id, calibration::JobStatus::kSucceeded).status().code(),
            absl::StatusCode::kFailedPrecondition);
  calibration::CalibrationResult bad = SampleResult(Method::kPaper);
  bad.devices[0].stderr_ticks = -1;
  EXPECT_EQ(calibrations().Complete(job->id, bad).status().code(),
            absl::StatusCode::kInvalidArgument);
  bad = SampleResult(Method::kPaper);
  bad.excluded_pairs[0].reason = "";
  const absl::Status no_reason = calibrations().Complete(job->id, bad).status();
  EXPECT_EQ(no_reason.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(no_reason.message(), HasSubstr("excluded pair"));
  EXPECT_EQ(calibrations().GetJob(job->id)->status, calibration::JobStatus::kRunning);
  auto cancelled = calibrations().SetStatus(job->id, calibration::JobStatus::kCancelled);
  ASSERT_TRUE(cancelled.ok());
  EXPECT_EQ(cancelled->status, calibration::JobStatus::kCancelled);
}

TEST_F(StorageCalibrationsTest, MissingStandardErrorReadsBackAsNaN) {
  auto job = calibrations().CreateJob(Method::kRough, "{}");
  ASSERT_TRUE(calibrations().SetStatus(job->id, calibration::JobStatus::kRunning).ok());
  calibration::CalibrationResult result = SampleResult(Method::kRough);
  result.devices[0].stderr_ticks = std::numeric_limits<double>::quiet_NaN();
  result.pairs[0].median_error_after_m = std::numeric_limits<double>::quiet_NaN();
  ASSERT_TRUE(calibrations().Complete(job->id, result).ok());
  auto back = calibrations().GetResult(job->id);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(std::isnan(back->devices[0].stderr_ticks));
  EXPECT_TRUE(std::isnan(back->pairs[0].median_error_after_m));
  back->pairs[0].median_error_after_m = 0;  // NaN != NaN in the field-wise comparison
  result.pairs[0].median_error_after_m = 0;
  EXPECT_EQ(*back, result);
  result.devices[0].stderr_ticks = std::numeric_limits<double>::infinity();
  const int64_t next = calibrations().CreateJob(Method::kRough, "{}")->id;
  ASSERT_TRUE(calibrations().SetStatus(next, calibration::JobStatus::kRunning).ok());
  EXPECT_EQ(calibrations().Complete(next, result).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(StorageCalibrationsTest, ListJobsNewestFirst) {
  const std::vector<Method> methods = calibration::AllMethods();
  for (Method m : methods) ASSERT_TRUE(calibrations().CreateJob(m, "").ok());
  auto jobs = calibrations().ListJobs(3);
  ASSERT_TRUE(jobs.ok());
  ASSERT_EQ(jobs->size(), 3u);
  EXPECT_EQ((*jobs)[0].method, methods[methods.size() - 1]);
  EXPECT_EQ((*jobs)[2].method, methods[methods.size() - 3]);
  EXPECT_EQ(calibrations().ListJobs()->size(), methods.size());
}

// Watchers wait on the store's count of job writes instead of polling it: every write that a
// watcher shows (created, status, progress, result, activation) counts, and a wait ends with it.
TEST_F(StorageCalibrationsTest, EveryJobWriteWakesTheWatchers) {
  uint64_t seen = calibrations().job_changes();
  auto job = calibrations().CreateJob(Method::kPaper, "{}");
  ASSERT_TRUE(job.ok());
  EXPECT_EQ(calibrations().WaitForJobChange(seen, std::chrono::milliseconds(0)), seen + 1);
  seen = calibrations().job_changes();
  ASSERT_TRUE(calibrations().SetStatus(job->id, calibration::JobStatus::kRunning).ok());
  EXPECT_EQ(calibrations().job_changes(), ++seen);
  // A waiter on another thread is woken by the progress write (its timeout is far off).
  std::atomic<uint64_t> woke{0};
  std::thread waiter(
      [&] { woke = calibrations().WaitForJobChange(seen, std::chrono::seconds(60)); });
  ASSERT_TRUE(calibrations().SetProgress(job->id, 0.5).ok());
  waiter.join();
  EXPECT_EQ(woke, seen + 1);
  seen = woke;
  ASSERT_TRUE(calibrations().Complete(job->id, SampleResult(Method::kPaper)).ok());
  EXPECT_EQ(calibrations().job_changes(), ++seen);
  ASSERT_TRUE(calibrations().SetActive(job->id).ok());
  EXPECT_EQ(calibrations().job_changes(), ++seen);
  // A refused write changes nothing.
  EXPECT_FALSE(calibrations().SetProgress(job->id, 0.7).ok());
  EXPECT_EQ(calibrations().job_changes(), seen);
}

}  // namespace
}  // namespace uwb::storage
