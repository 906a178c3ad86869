// Store::Backup while ingest runs, and the WAL checkpoint on close: the copy, or the .db file
// alone after a clean close, must be a complete, valid store.
#include <sys/stat.h>

#include <atomic>
#include <filesystem>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::MakeSamples;
using test::OpenAt;
using test::RawDb;
using test::TempDir;
using ::testing::HasSubstr;

int64_t CountOf(const std::string& path, const std::string& table) {
  RawDb raw(path, SQLITE_OPEN_READONLY);
  return std::stoll(raw.Query("SELECT count(*) FROM " + table));
}

TEST(StorageBackupTest, CopyWhileIngestingIsAValidStoreWithEveryCommittedSample) {
  TempDir dir;
  auto store = OpenAt(dir.File("uwb.db"));
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->calibrations().CreateJob(calibration::Method::kBest, "{}").ok());
  ASSERT_TRUE((*store)->Write({"gw-a", MakeSamples({"A", "B", "C"}, 3000, 1)}).ok());

  // A second gateway keeps committing while the copy is made.
  std::atomic<bool> stop = false;
  std::atomic<int64_t> batches = 0;
  std::thread ingest([&] {
    for (uint64_t b = 0; !stop; ++b) {
      auto written = (*store)->Write({"gw-b", MakeSamples({"A", "B"}, 200, b * 200)});
      ASSERT_TRUE(written.ok()) << written.status();
      ++batches;
    }
  });
  while (batches < 2) std::this_thread::yield();
  const int64_t committed_before = (*store)->stats().samples_inserted;
  auto info = (*store)->Backup(dir.File("copy.db"));
  stop = true;
  ingest.join();
  ASSERT_TRUE(info.ok()) << info.status();

  EXPECT_EQ(info->path, dir.File("copy.db"));
  EXPECT_EQ(info->bytes, static_cast<int64_t>(std::filesystem::file_size(dir.File("copy.db"))));
  EXPECT_GE(info->samples, committed_before) << "every sample committed before the call";
  EXPECT_LE(info->samples, (*store)->stats().samples_inserted);
  EXPECT_EQ(info->calibration_jobs, 1);
  EXPECT_FALSE(std::filesystem::exists(dir.File("copy.db-wal"))) << "the copy is one file";
  {
    RawDb raw(dir.File("copy.db"), SQLITE_OPEN_READONLY);
    EXPECT_EQ(raw.Query("PRAGMA integrity_check"), "ok");
    EXPECT_EQ(raw.Query("SELECT count(*) FROM samples"), std::to_string(info->samples));
  }
  struct stat st;
  ASSERT_EQ(stat(dir.File("copy.db").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);

  // The copy opens as a store of its own, with gw-a's 3000 samples among the rest.
  store->reset();
  auto restored = OpenAt(dir.File("copy.db"));
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ(*(*restored)->Write({"gw-a", MakeSamples({"A", "B", "C"}, 3000, 1)}),
            (IngestResult{0, 3000}))
      << "the copy deduplicates what it already holds";
}

TEST(StorageBackupTest, NeverOverwritesAnExistingFile) {
  TempDir dir;
  auto store = OpenAt(dir.File("uwb.db"));
  ASSERT_TRUE(store.ok());
  test::WriteBytes(dir.File("taken.db"), "precious");
  auto info = (*store)->Backup(dir.File("taken.db"));
  EXPECT_EQ(info.status().code(), absl::StatusCode::kAlreadyExists) << info.status();
  EXPECT_THAT(info.status().message(), HasSubstr(dir.File("taken.db")));
  EXPECT_EQ(test::ReadBytes(dir.File("taken.db")), "precious");
  EXPECT_EQ((*store)->Backup(dir.File("uwb.db")).status().code(), absl::StatusCode::kAlreadyExists);
}

TEST(StorageBackupTest, AfterACleanCloseTheDbFileAloneIsComplete) {
  TempDir dir;
  const std::string path = dir.File("uwb.db");
  {
    auto store = OpenAt(path);
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->Write({"gw", MakeSamples({"A", "B"}, 1500, 1)}).ok());
    ASSERT_TRUE((*store)->calibrations().CreateJob(calibration::Method::kPaper, "{}").ok());
    // Another process (a monitoring sqlite3 shell) has the file open: SQLite's own checkpoint
    // on the last close does not happen then, so only the store's own checkpoint saves the day.
    RawDb bystander(path, SQLITE_OPEN_READONLY);
    ASSERT_EQ(bystander.Query("SELECT count(*) FROM device_keys"), "2");
    store->reset();
    // What an operator's `cp uwb.db` takes after stopping the server.
    std::filesystem::copy_file(path, dir.File("plain-copy.db"));
  }
  EXPECT_EQ(CountOf(dir.File("plain-copy.db"), "samples"), 1500);
  EXPECT_EQ(CountOf(dir.File("plain-copy.db"), "calibration_jobs"), 1);
  RawDb raw(dir.File("plain-copy.db"), SQLITE_OPEN_READONLY);
  EXPECT_EQ(raw.Query("PRAGMA integrity_check"), "ok");
}

}  // namespace
}  // namespace uwb::storage
