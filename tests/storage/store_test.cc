// The Store's ingest path: opening, idempotent batches, validation, backpressure, durability
// settings and the completion-after-commit contract.
#include "storage/store.h"

#include <atomic>
#include <filesystem>
#include <future>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/core/ds_twr.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::MakeSample;
using test::MakeSamples;
using test::RawDb;
using test::TempDir;
using ::testing::HasSubstr;

StoreOptions Options(const TempDir& dir) {
  StoreOptions options;
  options.path = dir.File("uwb.db");
  return options;
}

TEST(StorageStoreTest, CreatesParentFolderAndWalFile) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("nested/deeper/uwb.db");
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_TRUE(std::filesystem::exists(options.path));
  RawDb raw(options.path, SQLITE_OPEN_READONLY);
  EXPECT_EQ(raw.Query("PRAGMA journal_mode"), "wal");
}

TEST(StorageStoreTest, RefusesBadOptionsNamingTheField) {
  TempDir dir;
  StoreOptions options = Options(dir);
  options.path = ":memory:";
  EXPECT_THAT(Store::Open(options).status().message(), HasSubstr("path = ':memory:'"));
  options = Options(dir);
  options.queue_capacity_samples = 0;
  auto status = Store::Open(options).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("queue_capacity_samples = '0'"));
}

TEST(StorageStoreTest, BothDurabilitiesCommitAndReopen) {
  EXPECT_EQ(StoreOptions().durability, Durability::kFull) << "documented default";
  for (Durability durability : {Durability::kFull, Durability::kNormal}) {
    TempDir dir;
    StoreOptions options = Options(dir);
    options.durability = durability;
    {
      auto store = Store::Open(options);
      ASSERT_TRUE(store.ok()) << store.status();
      EXPECT_EQ(*(*store)->Write({"gw-1", MakeSamples({"A0", "A1"}, 100, 1)}),
                (IngestResult{100, 0}));
    }
    auto reopened = Store::Open(options);
    ASSERT_TRUE(reopened.ok()) << reopened.status();
    EXPECT_EQ(*(*reopened)->samples().CountSamples(), 100);
  }
}

TEST(StorageStoreTest, WriteReportsInsertedThenDuplicatesForAResentBatch) {
  TempDir dir;
  auto store = Store::Open(Options(dir));
  ASSERT_TRUE(store.ok()) << store.status();
  IngestBatch batch{"gw-1", MakeSamples({"A0", "A1", "T0"}, 500, 1)};
  auto first = (*store)->Write(batch);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(*first, (IngestResult{500, 0}));
  auto again = (*store)->Write(batch);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(*again, (IngestResult{0, 500}));
  // Half old, half new.
  IngestBatch overlap{"gw-1", MakeSamples({"A0", "A1", "T0"}, 500, 251)};
  EXPECT_EQ(*(*store)->Write(overlap), (IngestResult{250, 250}));
  // The same seq from another gateway is a different sample.
  IngestBatch other{"gw-2", MakeSamples({"A0", "A1", "T0"}, 10, 1)};
  EXPECT_EQ(*(*store)->Write(other), (IngestResult{10, 0}));
  EXPECT_EQ(*(*store)->samples().CountSamples(), 760);
  const StoreStats stats = (*store)->stats();
  EXPECT_EQ(stats.samples_inserted, 760);
  EXPECT_EQ(stats.samples_duplicate, 750);
  EXPECT_EQ(stats.queue_samples, 0);
}

TEST(StorageStoreTest, RepeatedSeqWithinABatchIsOneSample) {
  TempDir dir;
  auto store = Store::Open(Options(dir));
  ASSERT_TRUE(store.ok()) << store.status();
  std::vector<RangingSample> samples = MakeSamples({"A0", "A1"}, 3, 7);
  samples.push_back(samples[1]);
  EXPECT_EQ(*(*store)->Write({"gw-1", samples}), (IngestResult{3, 1}));
}

TEST(StorageStoreTest, SamplesWithoutSeqAreDedupedByTheirContent) {
  TempDir dir;
  auto store = Store::Open(Options(dir));
  ASSERT_TRUE(store.ok()) << store.status();
  std::vector<RangingSample> samples = {MakeSample("A0", "A1", 5, std::nullopt, "", 1),
                                        MakeSample("A0", "A1", 6, std::nullopt, "", 2)};
  EXPECT_EQ(*(*store)->Write({"gw-1", samples}), (IngestResult{2, 0}));
  // The same exchanges again (a resent log): duplicates, even when the receive time differs.
  samples[0].time_ns = 99;
  EXPECT_EQ(*(*store)->Write({"gw-1", samples}), (IngestResult{0, 2}));
  EXPECT_EQ(*(*store)->samples().CountSamples(), 2);
  auto stored = (*store)->samples().ReadSamples({});
  ASSERT_TRUE(stored.ok()) << stored.status();
  for (const RangingSample& s : *stored) EXPECT_FALSE(s.seq) << "the store's own seq is hidden";
}

// Without seq, where a row goes depends on the 17.2 s turn ("lap") of the initiator's clock
// that its time falls in. A resend is still a duplicate: with the same time_ns at any later
// moment, and with a server time a few seconds later even across a lap boundary.
TEST(StorageStoreTest, SeqlessResendsAreDuplicatesAcrossALapBoundary) {
  TempDir dir;
  auto store = Store::Open(Options(dir));
  ASSERT_TRUE(store.ok()) << store.status();
  constexpr int64_t kLapNs = 17'207'401'026;  // 2^40 ticks
  RangingSample s = MakeSample("A0", "A1", 0, std::nullopt, "", 7);
  // A time 1 s before the lap boundary of this sample's poll_tx.
  const int64_t poll_tx_ns = static_cast<int64_t>(static_cast<long double>(s.timestamps.poll_tx) *
                                                  1e9L / (128.0L * 499.2e6L));
  const int64_t boundary_ns = 1'767'225'600'000'000'000 / kLapNs * kLapNs + poll_tx_ns + kLapNs;
  s.time_ns = boundary_ns - 1'000'000'000;
  EXPECT_EQ(*(*store)->Write({"gw-1", {s}}), (IngestResult{1, 0}));
  RangingSample late = s;
  late.time_ns = boundary_ns + 2'000'000'000;  // resent 3 s later, in the next lap
  EXPECT_EQ(*(*store)->Write({"gw-1", {late}}), (IngestResult{0, 1}));
  // Hours later with the gateway's own time: the same row.
  EXPECT_EQ(*(*store)->Write({"gw-1", {s}}), (IngestResult{0, 1}));
  // A different exchange at the late time is stored.
  RangingSample other = MakeSample("A0", "A1", *late.time_ns, std::nullopt, "", 8);
  EXPECT_EQ(*(*store)->Write({"gw-1", {other}}), (IngestResult{1, 0}));
  EXPECT_EQ(*(*store)->samples().CountSamples(), 2);
}

TEST(StorageStoreTest, ARestartedGatewayIsStoredNotCountedAsDuplicates) {
  TempDir dir;
  auto store = Store::Open(Options(dir));
  ASSERT_TRUE(store.ok()) << store.status();
  // The first life of gw-1: seqs 1..50.
  std::vector<RangingSample> first = MakeSamples({"A0", "A1", "T0"}, 50, 1);
  EXPECT_EQ(*(*store)->Write({"gw-1", first}), (IngestResult{50, 0, 0}));
  // After a reboot it counts from 1 again, with new exchanges: stored, and flagged.
  std::vector<RangingSample> second;
  for (uint64_t k = 1; k <= 30; ++k) {
    second.push_back(
        MakeSample("A0", "T0", 5'000'000'000 + static_cast<int64_t>(k), k, "", 1000 + k));
  }
  EXPECT_EQ(*(*store)->Write({"gw-1", second}), (IngestResult{30, 0, 30}));
  // Its resend after a dropped ack is a duplicate; numbers past the old ones are not reuses.
  EXPECT_EQ(*(*store)->Write({"gw-1", second}), (IngestResult{0, 30, 0}));
  EXPECT_EQ(*(*store)->Write({"gw-1", {MakeSample("A0", "T0", 7, 51, "", 5000)}}),
            (IngestResult{1, 0, 0}));
  // Another gateway's seqs are its own.
  EXPECT_EQ(*(*store)->Write({"gw-2", MakeSamples({"A0", "A1"}, 10, 1)}), (IngestResult{10, 0, 0}));
  EXPECT_EQ(*(*store)->samples().CountSamples(), 91);
  EXPECT_EQ((*store)->stats().samples_reused_seq, 30);
}

TEST(StorageStoreTest, ReusedSeqsAreFoundAfterReopening) {
  TempDir dir;
  {
    auto store = Store::Open(Options(dir));
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->Write({"gw-1", MakeSamples({"A0", "A1"}, 20, 1)}).ok());
  }
  auto store = Store::Open(Options(dir));  // the highest seq per gateway is read back
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->Write({"gw-1", {MakeSample("A0", "A1", 7, 5, "", 777)}}),
            (IngestResult{1, 0, 1}));
}

TEST(StorageStoreTest, StoredRowsRoundTripWithRawTofAndDefaultTime) {
  TempDir dir;
  StoreOptions options = Options(dir);
  options.now_ns = [] { return int64_t{42'000}; };
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  RangingSample with_time = MakeSample("A0", "T7", 123, 1, "gw-1", 5);
  RangingSample without_time = MakeSample("T7", "A0", 0, 2, "", 6);
  without_time.time_ns.reset();
  without_time.rx_power_dbm.reset();
  ASSERT_TRUE((*store)->Write({"gw-1", {with_time, without_time}}).ok());

  auto read = (*store)->samples().ReadSamples({});
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), 2u);
  EXPECT_EQ((*read)[0], with_time);
  RangingSample expected = without_time;
  expected.gateway = "gw-1";
  expected.time_ns = 42'000;  // stamped with the store's clock
  EXPECT_EQ((*read)[1], expected);

  SampleQuery query;
  std::vector<double> tofs;
  ASSERT_TRUE((*store)
                  ->samples()
                  .ForEachSample(query,
                                 [&](const SampleChunk& chunk) {
                                   for (const auto& s : chunk.samples)
                                     tofs.push_back(s.ads_tof_ticks);
                                   return absl::OkStatus();
                                 })
                  .ok());
  ASSERT_EQ(tofs.size(), 2u);
  const double expected_tof = AdsTofTicks(ComputeIntervals(with_time.timestamps));
  EXPECT_NEAR(tofs[0], expected_tof, 1e-9) << "stored raw ADS ToF";
}

TEST(StorageStoreTest, InvalidBatchIsRefusedWholeWithTheSampleAndField) {
  TempDir dir;
  auto store = Store::Open(Options(dir));
  ASSERT_TRUE(store.ok()) << store.status();
  std::vector<RangingSample> samples = MakeSamples({"A0", "A1"}, 3, 1);
  samples[2].timestamps.resp_rx = uint64_t{1} << 40;
  auto result = (*store)->Write({"gw-1", samples});
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(result.status().message(), HasSubstr("sample 2: resp_rx = '1099511627776'"));

  samples = MakeSamples({"A0", "A1"}, 3, 1);
  samples[1].gateway = "gw-9";
  result = (*store)->Write({"gw-1", samples});
  EXPECT_THAT(result.status().message(), HasSubstr("sample 1: gateway = 'gw-9'"));
  EXPECT_EQ((*store)->Write({"", samples}).status().code(), absl::StatusCode::kInvalidArgument);
  samples[1].gateway.clear();
  samples[0].initiator.clear();
  EXPECT_THAT((*store)->Write({"gw-1", samples}).status().message(),
              HasSubstr("sample 0: initiator"));
  EXPECT_EQ(*(*store)->samples().CountSamples(), 0);
}

TEST(StorageStoreTest, CompletionFiresOnlyAfterTheCommitIsVisible) {
  TempDir dir;
  StoreOptions options = Options(dir);
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  std::atomic<int> violations{0};
  std::atomic<int> done{0};
  for (int b = 0; b < 20; ++b) {
    const uint64_t first = static_cast<uint64_t>(b) * 100 + 1;
    ASSERT_TRUE((*store)
                    ->Submit({"gw-1", MakeSamples({"A0", "A1"}, 100, first)},
                             [&, first](absl::StatusOr<IngestResult> result) {
                               // Another connection must already see the batch's last row.
                               RawDb raw(options.path, SQLITE_OPEN_READONLY);
                               const std::string found = raw.Query(absl::StrCat(
                                   "SELECT count(*) FROM samples WHERE seq = ", first + 99));
                               if (!result.ok() || found != "1") ++violations;
                               ++done;
                             })
                    .ok());
  }
  ASSERT_TRUE((*store)->Flush().ok());
  EXPECT_EQ(done.load(), 20);
  EXPECT_EQ(violations.load(), 0);
}

TEST(StorageStoreTest, FullQueueBlocksSubmitAndFailsTrySubmit) {
  TempDir dir;
  StoreOptions options = Options(dir);
  options.queue_capacity_samples = 100;
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  // Hold the writer inside the first batch's completion, so nothing drains.
  // std::promise rather than absl::Notification: visible to ThreadSanitizer.
  std::promise<void> writer_held, release;
  std::shared_future<void> released = release.get_future().share();
  ASSERT_TRUE((*store)
                  ->Submit({"gw-1", MakeSamples({"A0", "A1"}, 10, 1)},
                           [&](absl::StatusOr<IngestResult>) {
                             writer_held.set_value();
                             released.wait();
                           })
                  .ok());
  writer_held.get_future().wait();
  ASSERT_TRUE((*store)->TrySubmit({"gw-1", MakeSamples({"A0", "A1"}, 60, 100)}, nullptr).ok());
  ASSERT_TRUE((*store)->TrySubmit({"gw-1", MakeSamples({"A0", "A1"}, 40, 200)}, nullptr).ok());
  absl::Status full = (*store)->TrySubmit({"gw-1", MakeSamples({"A0", "A1"}, 1, 300)}, nullptr);
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted) << full;
  // The held batch is committed already; 100 wait.
  EXPECT_EQ((*store)->stats().queue_samples, 100);

  std::atomic<bool> returned{false};
  std::thread blocked([&] {
    EXPECT_TRUE((*store)->Submit({"gw-1", MakeSamples({"A0", "A1"}, 5, 400)}, nullptr).ok());
    returned = true;
  });
  absl::SleepFor(absl::Milliseconds(100));
  EXPECT_FALSE(returned.load()) << "Submit returned while the queue was full";
  release.set_value();
  blocked.join();
  ASSERT_TRUE((*store)->Flush().ok());
  EXPECT_EQ(*(*store)->samples().CountSamples(), 115);
}

TEST(StorageStoreTest, OversizedBatchIsAcceptedAloneAndSplitTransactionsKeepBatchesWhole) {
  TempDir dir;
  StoreOptions options = Options(dir);
  options.queue_capacity_samples = 50;
  options.max_transaction_samples = 50;
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->Write({"gw-1", MakeSamples({"A0", "A1"}, 500, 1)}), (IngestResult{500, 0}));
}

TEST(StorageStoreTest, ClosingCommitsEverythingAccepted) {
  TempDir dir;
  StoreOptions options = Options(dir);
  std::atomic<int64_t> acknowledged{0};
  {
    auto store = Store::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    for (int b = 0; b < 50; ++b) {
      ASSERT_TRUE((*store)
                      ->Submit({"gw-1", MakeSamples({"A0", "A1"}, 20, b * 20)},
                               [&](absl::StatusOr<IngestResult> r) {
                                 if (r.ok()) acknowledged += r->inserted;
                               })
                      .ok());
    }
  }  // destructor drains
  EXPECT_EQ(acknowledged.load(), 1000);
  RawDb raw(options.path, SQLITE_OPEN_READONLY);
  EXPECT_EQ(raw.Query("SELECT count(*) FROM samples"), "1000");
}

TEST(StorageStoreTest, ManyConcurrentGatewaysNeverLoseOrDuplicate) {
  TempDir dir;
  StoreOptions options = Options(dir);
  options.queue_capacity_samples = 2000;  // small, so submitters do block
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  constexpr int kGateways = 6, kBatches = 40, kPerBatch = 50;
  std::atomic<int64_t> inserted{0}, errors{0};
  std::vector<std::thread> threads;
  for (int g = 0; g < kGateways; ++g) {
    threads.emplace_back([&, g] {
      for (int b = 0; b < kBatches; ++b) {
        // Every batch is sent twice, as a gateway resending after a lost ack would.
        for (int copy = 0; copy < 2; ++copy) {
          absl::Status s = (*store)->Submit(
              {absl::StrCat("gw-", g), MakeSamples({"A0", "A1", "A2"}, kPerBatch, b * kPerBatch)},
              [&](absl::StatusOr<IngestResult> r) {
                if (r.ok()) {
                  inserted += r->inserted;
                } else {
                  ++errors;
                }
              });
          if (!s.ok()) ++errors;
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  ASSERT_TRUE((*store)->Flush().ok());
  EXPECT_EQ(errors.load(), 0);
  EXPECT_EQ(inserted.load(), kGateways * kBatches * kPerBatch);
  EXPECT_EQ(*(*store)->samples().CountSamples(), kGateways * kBatches * kPerBatch);
  EXPECT_GT((*store)->stats().transactions, 0);
}

// Issue 25, item 6: under --max-db-mb health went SERVING between failing batches. The probe
// wrote 1 MiB, which fitted where a transaction of many batches did not, and cleared the
// failure. It now asks for as much room as the refused transaction's samples take.
TEST(StorageStoreTest, TheProbeAsksForTheRoomTheRefusedWriteNeeded) {
  test::TempDir dir;
  StoreOptions options;
  options.path = dir.File("uwb.db");
  auto store = Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  // Room for a probe of 1 MiB, not for the batch below (30 000 samples, about 5 MB).
  const int64_t size = static_cast<int64_t>(std::filesystem::file_size(options.path));
  ASSERT_TRUE((*store)->SetMaxSizeBytes(size + (3 << 20)).ok());
  IngestBatch batch;
  batch.gateway = "gw-big";
  for (int k = 0; k < 30000; ++k) {
    const uint64_t n = static_cast<uint64_t>(k + 1);
    batch.samples.push_back(
        test::MakeSample(absl::StrCat("T", k % 50), absl::StrCat("A", k % 7), 1000 + k, n, "", n));
  }
  EXPECT_FALSE((*store)->Write(std::move(batch)).ok());
  EXPECT_GT((*store)->stats().failing_writes, 0);
  EXPECT_EQ((*store)->stats().last_failed_samples, 30000);
  EXPECT_FALSE((*store)->ProbeWrite().ok()) << "a 1 MiB probe fitted where the batch did not";
  EXPECT_GT((*store)->stats().failing_writes, 0) << "health would say SERVING";
  // Room again: the probe says so, and the failure is cleared.
  ASSERT_TRUE((*store)->SetMaxSizeBytes(0).ok());
  EXPECT_TRUE((*store)->ProbeWrite().ok());
  EXPECT_EQ((*store)->stats().failing_writes, 0);
}

}  // namespace
}  // namespace uwb::storage
