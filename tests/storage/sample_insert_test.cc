// KeyInterner's bounded caches: never more ids cached than the capacity, an evicted id gets its
// same key back from SQLite, ids in steady use stay cached; and the store keeps every sample's
// ids right when its cache is far smaller than the ids it sees.
#include "storage/internal/sample_insert.h"

#include <map>

#include "gtest/gtest.h"
#include "storage/internal/schema.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using internal::Connection;
using internal::KeyInterner;

std::unique_ptr<Connection> OpenMigrated(const std::string& path) {
  auto db = Connection::Open(path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, 1000);
  EXPECT_TRUE(db.ok()) << db.status();
  EXPECT_TRUE(internal::Migrate(**db).ok());
  // As in the writer, keys are created inside a transaction (and one fsync, not one per id).
  EXPECT_TRUE((*db)->Exec("BEGIN IMMEDIATE").ok());
  return std::move(*db);
}

TEST(KeyInternerTest, CachesAtMostItsCapacityAndEvictedIdsKeepTheirKeys) {
  test::TempDir dir;
  auto db = OpenMigrated(dir.File("keys.db"));
  KeyInterner keys(*db, /*capacity=*/8);
  std::map<std::string, int32_t> first;
  for (int k = 0; k < 100; ++k) {
    const std::string id = absl::StrCat("T", k);
    absl::StatusOr<int32_t> key = keys.Device(id);
    ASSERT_TRUE(key.ok()) << key.status();
    first[id] = *key;
    EXPECT_LE(keys.cached_devices(), 8u) << "after " << id;
  }
  for (const auto& [id, key] : first) {
    absl::StatusOr<int32_t> again = keys.Device(id);
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(*again, key) << id;  // looked up again, not created again
  }
  EXPECT_EQ(*db->QueryInt("SELECT count(*) FROM device_keys"), 100);

  for (int k = 0; k < 20; ++k) {
    ASSERT_TRUE(keys.Gateway(absl::StrCat("gw-", k), 1).ok());
    EXPECT_LE(keys.cached_gateways(), 8u);
  }
  EXPECT_EQ(*keys.Gateway("gw-0", 1), *db->QueryInt("SELECT key FROM gateways WHERE id = 'gw-0'"));
  keys.Clear();
  EXPECT_EQ(keys.cached_devices(), 0u);
  EXPECT_EQ(keys.cached_gateways(), 0u);
}

// Which ids are still cached is observable by deleting their rows behind the cache's back: a
// cached id returns its old key, a forgotten one is created again under a new key.
TEST(KeyInternerTest, IdsInSteadyUseSurviveAFloodOfNewIds) {
  test::TempDir dir;
  auto db = OpenMigrated(dir.File("keys.db"));
  KeyInterner keys(*db, /*capacity=*/16);
  const int32_t hot = *keys.Device("A0");
  const int32_t cold = *keys.Device("A1");
  ASSERT_TRUE(db->Exec("DELETE FROM device_keys WHERE id IN ('A0', 'A1')").ok());
  for (int k = 0; k < 1000; ++k) {
    ASSERT_TRUE(keys.Device(absl::StrCat("T", k)).ok());
    ASSERT_EQ(*keys.Device("A0"), hot) << "A0 was evicted after " << k << " new ids";
  }
  EXPECT_NE(*keys.Device("A1"), cold);  // not used during the flood: forgotten
}

TEST(KeyInternerTest, StoreWithATinyCacheStoresEverySampleUnderItsIds) {
  test::TempDir dir;
  StoreOptions options;
  options.path = dir.File("uwb.db");
  options.key_cache_ids = 4;
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  std::vector<RangingSample> sent;
  for (int round = 0; round < 2; ++round) {  // the second round revisits evicted ids
    IngestBatch batch;
    batch.gateway = absl::StrCat("gw-", round);
    for (int k = 0; k < 50; ++k) {
      const uint64_t n = static_cast<uint64_t>(round * 50 + k);
      batch.samples.push_back(test::MakeSample(absl::StrCat("T", k), absl::StrCat("A", k % 3),
                                               1000 + static_cast<int64_t>(n), n, "", n));
    }
    sent.insert(sent.end(), batch.samples.begin(), batch.samples.end());
    absl::StatusOr<IngestResult> written = (*store)->Write(std::move(batch));
    ASSERT_TRUE(written.ok()) << written.status();
    EXPECT_EQ(written->inserted, 50);
  }
  absl::StatusOr<std::vector<RangingSample>> read = (*store)->samples().ReadSamples({});
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), sent.size());
  for (size_t k = 0; k < sent.size(); ++k) {
    EXPECT_EQ((*read)[k].initiator, sent[k].initiator) << "sample " << k;
    EXPECT_EQ((*read)[k].responder, sent[k].responder) << "sample " << k;
  }

  options.path = dir.File("other.db");
  options.key_cache_ids = 1;
  EXPECT_EQ(Store::Open(options).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace uwb::storage
