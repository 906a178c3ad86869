// Admin.Backup through a real server on loopback while samples are being committed, downloaded by
// the client library into a real file: a valid store with every sample committed before the call.
#include <sqlite3.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <thread>

#include "client/backup.h"
#include "client/sim/scenario.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

using ::testing::HasSubstr;

std::string QueryText(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  std::string value;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr) == SQLITE_OK &&
      sqlite3_step(stmt) == SQLITE_ROW) {
    value = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
  }
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return value;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

std::vector<std::string> FilesIn(const std::filesystem::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    names.push_back(entry.path().filename().string());
  }
  return names;
}

TEST(AdminServiceTest, BackupWhileIngestingIsACompleteValidStore) {
  test::TempDir dir("admin-backup");
  std::filesystem::create_directories(dir.path() / "server");
  ServerConfig config = test::WithTestTokens();
  config.store.path = (dir.path() / "server" / "uwb.db").string();
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  storage::Store& store = server->store();
  ASSERT_TRUE(store.calibrations().CreateJob(calibration::Method::kBest, "{}").ok());
  // Enough samples for a copy of several 1 MiB chunks.
  sim::JigParams jig{.devices = 4, .distance_m = 2, .samples_per_pair = 2500};
  std::vector<RangingSample> samples = sim::SimulateJig(jig, {}, {}, 3).samples;
  for (RangingSample& s : samples) s.gateway.clear();  // the batch's gateway applies
  const auto stored = store.Write({"gw-a", samples});
  ASSERT_TRUE(stored.ok()) << stored.status();

  std::atomic<bool> stop = false;
  std::atomic<int64_t> batches = 0;
  std::thread ingest([&] {
    for (uint64_t b = 0; !stop; ++b) {
      std::vector<RangingSample> batch(samples.begin(), samples.begin() + 100);
      for (size_t k = 0; k < batch.size(); ++k) batch[k].seq = b * 100 + k;
      ASSERT_TRUE(store.Write({"gw-live", batch}).ok());
      ++batches;
    }
  });
  while (batches < 2) std::this_thread::yield();
  const int64_t committed_before = store.stats().samples_inserted;
  const std::string file = (dir.path() / "copy.db").string();
  auto summary = client::DownloadBackup(test::ConnectionTo(*server, test::kOperatorToken), file,
                                        /*overwrite=*/false);
  stop = true;
  ingest.join();
  ASSERT_TRUE(summary.ok()) << summary.status();

  EXPECT_GT(summary->chunks, 1) << "the copy should span several chunks";
  EXPECT_EQ(summary->bytes, static_cast<int64_t>(std::filesystem::file_size(file)));
  EXPECT_EQ(summary->sha256_hex.size(), 64u);
  EXPECT_GE(summary->samples, committed_before);
  EXPECT_EQ(summary->calibration_jobs, 1);
  EXPECT_EQ(QueryText(file, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(QueryText(file, "SELECT count(*) FROM samples"), std::to_string(summary->samples));
  EXPECT_FALSE(std::filesystem::exists(file + ".partial"));
  for (const std::string& name : FilesIn(dir.path() / "server")) {
    EXPECT_THAT(name, ::testing::Not(HasSubstr(".backup-"))) << "the snapshot was not deleted";
  }

  // An existing file is kept without overwrite, replaced with it.
  const std::string before = ReadAll(file);
  auto again = client::DownloadBackup(test::ConnectionTo(*server, test::kOperatorToken), file,
                                      /*overwrite=*/false);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kAlreadyExists) << again.status();
  EXPECT_THAT(again.status().message(), HasSubstr("--force"));
  EXPECT_EQ(ReadAll(file), before);
  again = client::DownloadBackup(test::ConnectionTo(*server, test::kOperatorToken), file,
                                 /*overwrite=*/true);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(QueryText(file, "SELECT count(*) FROM samples"),
            std::to_string(store.stats().samples_inserted));

  // The copy is a store of its own: a server starts on it with everything in place.
  server.reset();
  ServerConfig restored = test::WithTestTokens();
  restored.store.path = file;
  auto second = test::StartServer(dir, restored);
  ASSERT_NE(second, nullptr);
  const int64_t n = static_cast<int64_t>(samples.size());
  EXPECT_EQ(*second->store().Write({"gw-a", samples}), (storage::IngestResult{0, n}))
      << "the restored store already holds (and deduplicates) every sample";
}

TEST(AdminServiceTest, ViewerMayNotTakeABackupAndNothingIsWritten) {
  test::TempDir dir("admin-viewer");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  const std::string file = (dir.path() / "copy.db").string();
  auto summary = client::DownloadBackup(test::ConnectionTo(*server, test::kViewerToken), file,
                                        /*overwrite=*/false);
  EXPECT_EQ(summary.status().code(), absl::StatusCode::kPermissionDenied) << summary.status();
  EXPECT_FALSE(std::filesystem::exists(file));
  EXPECT_FALSE(std::filesystem::exists(file + ".partial"));
}

TEST(AdminServiceTest, SnapshotsLeftByAKilledServerAreRemovedAtStart) {
  test::TempDir dir("admin-stale");
  const std::filesystem::path db = dir.path() / "uwb.db";
  const std::string stale = db.string() + ".backup-4242-1.tmp";
  const std::string unrelated = db.string() + ".backup-notes.txt";
  std::ofstream(stale) << "half a snapshot";
  std::ofstream(unrelated) << "not ours";
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  EXPECT_FALSE(std::filesystem::exists(stale));
  EXPECT_TRUE(std::filesystem::exists(unrelated));
}

}  // namespace
}  // namespace uwb
