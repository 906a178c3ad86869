// Retention: expired samples go in small steps, the rest stays, ingest keeps going meanwhile.
#include "storage/internal/retention.h"

#include <atomic>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::MakeSamples;
using test::TempDir;

constexpr int64_t kSecond = 1'000'000'000;
constexpr int64_t kStart = 1'000'000'000'000;  // MakeSamples' first time; 10 ms apart

StoreOptions RetentionOptions(const TempDir& dir, int64_t now_ns) {
  StoreOptions options;
  options.path = dir.File("uwb.db");
  options.sample_retention_ns = 10 * kSecond;
  options.retention_step_rows = 100;
  options.retention_interval_ns = 3600 * kSecond;  // automatic pass only at startup here
  options.now_ns = [now_ns] { return now_ns; };
  return options;
}

TEST(StorageRetentionTest, RunRetentionDeletesOnlyExpiredSamplesInSteps) {
  TempDir dir;
  // 3000 samples over 30 s; "now" is 35 s after the first: everything before 25 s expires.
  StoreOptions options = RetentionOptions(dir, kStart + 35 * kSecond);
  options.sample_retention_ns = 0;
  {
    auto store = Store::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->Write({"gw", MakeSamples({"A0", "A1"}, 3000, 0)}).ok());
    EXPECT_EQ((*store)->RunRetention().status().code(), absl::StatusCode::kFailedPrecondition);
  }
  options.sample_retention_ns = 10 * kSecond;
  options.retention_interval_ns = 3600 * kSecond;
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->Flush().ok());
  // The writer's own pass at startup and RunRetention together delete exactly the 2500.
  auto deleted = (*store)->RunRetention();
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  absl::Time deadline = absl::Now() + absl::Seconds(30);
  while ((*store)->stats().retention_deleted < 2500 && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  EXPECT_EQ((*store)->stats().retention_deleted, 2500);
  EXPECT_EQ(*(*store)->samples().CountSamples(), 500);
  int64_t oldest = INT64_MAX;
  ASSERT_TRUE((*store)
                  ->samples()
                  .ForEachSample({},
                                 [&](const SampleChunk& chunk) {
                                   for (const auto& s : chunk.samples)
                                     oldest = std::min(oldest, s.time_ns);
                                   return absl::OkStatus();
                                 })
                  .ok());
  EXPECT_EQ(oldest, kStart + 25 * kSecond);
  EXPECT_EQ(*(*store)->RunRetention(), 0);
}

TEST(StorageRetentionTest, StepIsBounded) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok());
  ASSERT_TRUE((*store)->Write({"gw", MakeSamples({"A0", "A1"}, 1000, 0)}).ok());
  store->reset();
  auto db = internal::Connection::Open(options.path, SQLITE_OPEN_READWRITE, 1000);
  ASSERT_TRUE(db.ok());
  ASSERT_TRUE((*db)->Exec("BEGIN").ok());
  EXPECT_EQ(*internal::DeleteExpiredSamples(**db, kStart + 100 * kSecond, 64), 64);
  ASSERT_TRUE((*db)->Exec("COMMIT").ok());
  EXPECT_EQ(*(*db)->QueryInt("SELECT count(*) FROM samples"), 936);
  EXPECT_EQ(*(*db)->QueryInt("SELECT min(seq) FROM samples"), 64) << "oldest first";
}

TEST(StorageRetentionTest, IngestContinuesDuringRetention) {
  TempDir dir;
  StoreOptions options = RetentionOptions(dir, kStart + 1000 * kSecond);
  options.sample_retention_ns = 0;
  {
    auto store = Store::Open(options);
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->Write({"gw-old", MakeSamples({"A0", "A1"}, 20000, 0)}).ok());
  }
  options.sample_retention_ns = 10 * kSecond;
  options.retention_step_rows = 500;
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok());
  std::atomic<int64_t> inserted{0};
  std::thread ingest([&] {
    for (int b = 0; b < 100; ++b) {
      auto r = (*store)->Write(
          {"gw-new", MakeSamples({"A0", "A1"}, 50, b * 50, kStart + 995 * kSecond)});
      if (r.ok()) inserted += r->inserted;
    }
  });
  auto deleted = (*store)->RunRetention();
  ingest.join();
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  ASSERT_TRUE((*store)->Flush().ok());
  EXPECT_EQ(inserted.load(), 5000);
  // The 20000 old samples are gone (some by the writer's startup pass); the new ones stay.
  absl::Time deadline = absl::Now() + absl::Seconds(30);
  while (*(*store)->samples().CountSamples() != 5000 && absl::Now() < deadline) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  EXPECT_EQ(*(*store)->samples().CountSamples(), 5000);
  EXPECT_EQ((*store)->stats().retention_deleted, 20000);
}

}  // namespace
}  // namespace uwb::storage
