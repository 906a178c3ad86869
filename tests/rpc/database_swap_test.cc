// Issue 25, item 6: a database moved away, or replaced by a copy, under a running server: its
// open connections go on writing to the old file, so acknowledged samples would go to a file
// nobody opens again, while health said SERVING. The real binary notices the path no longer
// names the file it opened, reports NOT_SERVING, logs why, and stops with exit 1 so that a
// supervisor starts it on what the path names now.
#include <filesystem>
#include <string>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

using std::chrono::seconds;

TEST(DatabaseSwapTest, ADatabaseReplacedUnderTheServerStopsItWithTheReason) {
  test::TempDir dir("database-swap");
  const std::filesystem::path db = dir.path() / "uwb.db";
  test::ServerProcess server({"--listen", "127.0.0.1:0", "--db", db.string(), "--insecure-no-auth"},
                             dir.path() / "server.log");
  ASSERT_TRUE(server.WaitForLog("event=server.started", seconds(60))) << server.Log();
  const std::string address = absl::StrCat("127.0.0.1:", test::ListeningPort(server.Log()));
  ASSERT_EQ(test::SendAll(address, "", test::JigSamples(2, 1), "gw-1").accepted, 12);
  // A restore done the wrong way: the file moved aside and a copy put in its place.
  std::filesystem::rename(db, dir.path() / "moved.db");
  std::filesystem::copy_file(dir.path() / "moved.db", db);
  const std::optional<int> code = server.WaitExit(std::chrono::seconds(60));
  ASSERT_TRUE(code.has_value()) << "still running: " << server.Log();
  EXPECT_EQ(*code, 1) << server.Log();
  EXPECT_EQ(test::LinesWith(server.Log(), {"event=server.database_lost", "was replaced"}).size(),
            1u)
      << server.Log();
}

TEST(DatabaseSwapTest, TheStoreTellsItsFileFromAnother) {
  test::TempDir dir("database-identity");
  storage::StoreOptions options;
  options.path = (dir.path() / "uwb.db").string();
  absl::StatusOr<std::unique_ptr<storage::Store>> store = storage::Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_TRUE((*store)->CheckFileIdentity().ok());
  std::filesystem::rename(options.path, dir.path() / "aside.db");
  const absl::Status removed = (*store)->CheckFileIdentity();
  EXPECT_EQ(removed.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(removed.message().find("was removed"), std::string::npos) << removed;
  std::filesystem::copy_file(dir.path() / "aside.db", options.path);
  const absl::Status replaced = (*store)->CheckFileIdentity();
  EXPECT_EQ(replaced.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(replaced.message().find("was replaced by another file"), std::string::npos) << replaced;
}

}  // namespace
}  // namespace uwb
