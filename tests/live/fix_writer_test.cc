// The position history's writer: fixes are stored in batches off the caller's thread; a full
// queue and a failing append are counted, never silent.
#include "server/live/fix_writer.h"

#include "gtest/gtest.h"
#include "tests/storage/test_util.h"

namespace uwb::live {
namespace {

std::unique_ptr<storage::Store> Open(const storage::test::TempDir& dir) {
  storage::StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = storage::Store::Open(options);
  EXPECT_TRUE(store.ok()) << store.status();
  return std::move(*store);
}

std::vector<PositionFix> Fixes(const std::string& tag, int n) {
  std::vector<PositionFix> fixes(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    fixes[static_cast<size_t>(k)].tag = tag;
    fixes[static_cast<size_t>(k)].time_ns = 1'000'000'000 + k;
    fixes[static_cast<size_t>(k)].x_m = k;
  }
  return fixes;
}

TEST(FixWriterTest, StoresEveryFixInBatches) {
  storage::test::TempDir dir;
  auto store = Open(dir);
  FixWriter writer(*store, 100'000, 64);
  for (int k = 0; k < 10; ++k) writer.Write(Fixes("T0", 100));
  writer.Flush();
  EXPECT_EQ(writer.stats().stored, 1000);
  EXPECT_EQ(writer.stats().queued, 0);
  auto track = store->positions().Track("T0");
  ASSERT_TRUE(track.ok());
  EXPECT_EQ(track->size(), 1000u);
}

TEST(FixWriterTest, AFullQueueAndARefusedAppendAreCounted) {
  storage::test::TempDir dir;
  auto store = Open(dir);
  {
    FixWriter writer(*store, 0, 64);  // no room at all
    writer.Write(Fixes("T0", 3));
    writer.Flush();
    EXPECT_EQ(writer.stats().dropped, 3);
    EXPECT_EQ(writer.stats().stored, 0);
  }
  FixWriter writer(*store, 100, 64);
  ::testing::internal::CaptureStderr();
  writer.Write(Fixes("", 2));  // the store refuses a fix without a tag (INVALID_ARGUMENT)
  writer.Flush();
  const std::string log = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(writer.stats().failed, 2);
  EXPECT_NE(log.find("event=positions.append_failed"), std::string::npos) << log;
}

}  // namespace
}  // namespace uwb::live
