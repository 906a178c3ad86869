// The calibration scan: device / pair / time filters, bounded chunks, stopping early, and
// readers running concurrently with the writer without ever seeing "database is locked".
#include "storage/samples.h"

#include <atomic>
#include <mutex>
#include <set>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::MakeSamples;
using test::TempDir;

class StorageSamplesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    StoreOptions options;
    options.path = dir_.File("uwb.db");
    auto store = Store::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = std::move(*store);
    // 4 devices -> 12 ordered pairs; seq k at time 1e12 + k * 10 ms.
    samples_ = MakeSamples({"A0", "A1", "A2", "T0"}, 1200, 0);
    ASSERT_TRUE(store_->Write({"gw-1", samples_}).ok());
  }

  // (initiator, responder, time) of every sample the query delivers, and the chunk sizes.
  std::multiset<std::tuple<std::string, std::string, int64_t>> Scan(
      const SampleQuery& query, std::vector<size_t>* chunk_sizes = nullptr) {
    std::multiset<std::tuple<std::string, std::string, int64_t>> seen;
    auto n = store_->samples().ForEachSample(query, [&](const SampleChunk& chunk) {
      if (chunk_sizes) chunk_sizes->push_back(chunk.samples.size());
      for (const StoredSample& s : chunk.samples) {
        seen.emplace((*chunk.device_ids)[s.initiator], (*chunk.device_ids)[s.responder], s.time_ns);
      }
      return absl::OkStatus();
    });
    EXPECT_TRUE(n.ok()) << n.status();
    EXPECT_EQ(n.value_or(-1), static_cast<int64_t>(seen.size()));
    return seen;
  }

  std::multiset<std::tuple<std::string, std::string, int64_t>> Expected(
      const std::function<bool(const RangingSample&)>& keep) {
    std::multiset<std::tuple<std::string, std::string, int64_t>> out;
    for (const RangingSample& s : samples_) {
      if (keep(s)) out.emplace(s.initiator, s.responder, *s.time_ns);
    }
    return out;
  }

  TempDir dir_;
  std::unique_ptr<Store> store_;
  std::vector<RangingSample> samples_;
};

TEST_F(StorageSamplesTest, EverythingInBoundedChunks) {
  std::vector<size_t> chunks;
  SampleQuery query;
  query.chunk_size = 500;
  EXPECT_EQ(Scan(query, &chunks), Expected([](const RangingSample&) { return true; }));
  EXPECT_THAT(chunks, ::testing::ElementsAre(500, 500, 200));
}

TEST_F(StorageSamplesTest, DeviceSetKeepsPairsWithinTheSet) {
  SampleQuery query;
  query.devices = {"A0", "A1", "unknown"};
  auto in = [](const std::string& d) { return d == "A0" || d == "A1"; };
  const auto expected =
      Expected([&](const RangingSample& s) { return in(s.initiator) && in(s.responder); });
  EXPECT_EQ(expected.size(), 200u);
  EXPECT_EQ(Scan(query), expected);
}

TEST_F(StorageSamplesTest, PairsAreUnorderedAndCombineWithTheWindow) {
  SampleQuery query;
  query.pairs = {{"T0", "A2"}};
  query.from_ns = 1'000'000'000'000 + int64_t{300} * 10'000'000;
  query.to_ns = 1'000'000'000'000 + int64_t{900} * 10'000'000;
  const auto expected = Expected([&](const RangingSample& s) {
    const bool pair = (s.initiator == "T0" && s.responder == "A2") ||
                      (s.initiator == "A2" && s.responder == "T0");
    return pair && *s.time_ns >= query.from_ns && *s.time_ns < query.to_ns;
  });
  EXPECT_EQ(expected.size(), 100u);
  EXPECT_EQ(Scan(query), expected);
}

TEST_F(StorageSamplesTest, WindowedScanIsInTimeOrder) {
  // Insert an older batch later: the window scan must still come out in time order.
  ASSERT_TRUE(store_->Write({"gw-2", MakeSamples({"A0", "A1"}, 50, 0, 999'000'000'000)}).ok());
  SampleQuery query;
  query.from_ns = 0;
  int64_t last = 0, count = 0;
  ASSERT_TRUE(store_->samples()
                  .ForEachSample(query,
                                 [&](const SampleChunk& chunk) {
                                   for (const StoredSample& s : chunk.samples) {
                                     EXPECT_GE(s.time_ns, last);
                                     last = s.time_ns;
                                     ++count;
                                   }
                                   return absl::OkStatus();
                                 })
                  .ok());
  EXPECT_EQ(count, 1250);
}

TEST_F(StorageSamplesTest, CallbackErrorStopsTheScan) {
  SampleQuery query;
  query.chunk_size = 100;
  int calls = 0;
  auto n = store_->samples().ForEachSample(query, [&](const SampleChunk&) {
    return ++calls == 3 ? absl::CancelledError("enough") : absl::OkStatus();
  });
  EXPECT_EQ(n.status().code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(calls, 3);
  // The reader connection is still usable afterwards.
  EXPECT_EQ(*store_->samples().CountSamples(), 1200);
}

TEST_F(StorageSamplesTest, RejectsAZeroChunk) {
  SampleQuery query;
  query.chunk_size = 0;
  EXPECT_EQ(store_->samples().ForEachSample(query, nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(StorageSamplesTest, ConcurrentWriterAndReadersNeverSeeLocked) {
  std::atomic<bool> stop{false};
  std::atomic<int64_t> reads{0};
  std::vector<std::string> errors;
  std::mutex errors_mu;
  std::vector<std::thread> readers;
  for (int r = 0; r < 3; ++r) {
    readers.emplace_back([&] {
      int64_t last_count = 0;
      while (!stop) {
        int64_t n = 0;
        auto status = store_->samples().ForEachSample({}, [&](const SampleChunk& chunk) {
          n += static_cast<int64_t>(chunk.samples.size());
          return absl::OkStatus();
        });
        auto jobs = store_->calibrations().ListJobs(5);
        std::lock_guard lock(errors_mu);
        if (!status.ok()) errors.push_back(std::string(status.status().message()));
        if (!jobs.ok()) errors.push_back(std::string(jobs.status().message()));
        // Snapshots only grow: a reader never sees a half-committed or vanished batch.
        if (status.ok() && (n < last_count || n % 100 != 0)) {
          errors.push_back(absl::StrCat("inconsistent snapshot of ", n, " samples"));
        }
        last_count = n;
        ++reads;
      }
    });
  }
  for (int b = 0; b < 200; ++b) {
    auto result = store_->Write({"gw-9", MakeSamples({"A0", "A1", "A2"}, 100, b * 100)});
    ASSERT_TRUE(result.ok()) << result.status();
    if (b % 50 == 0) {
      ASSERT_TRUE(store_->calibrations().CreateJob(calibration::Method::kPaper, "{}").ok());
    }
  }
  while (reads < 30) absl::SleepFor(absl::Milliseconds(5));
  stop = true;
  for (auto& t : readers) t.join();
  EXPECT_THAT(errors, ::testing::IsEmpty());
  EXPECT_EQ(*store_->samples().CountSamples(), 1200 + 200 * 100);
}

}  // namespace
}  // namespace uwb::storage
