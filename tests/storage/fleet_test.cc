// The device and gateway registry.
#include "storage/fleet.h"

#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::MakeSamples;
using test::TempDir;
using ::testing::HasSubstr;

class StorageFleetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    StoreOptions options;
    options.path = dir_.File("uwb.db");
    options.now_ns = [this] { return now_ns_.load(); };
    auto store = Store::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = std::move(*store);
  }
  TempDir dir_;
  std::atomic<int64_t> now_ns_{1000};
  std::unique_ptr<Store> store_;
};

TEST_F(StorageFleetTest, UpsertGetListDelete) {
  Device anchor;
  anchor.id = "A0";
  anchor.role = DeviceRole::kAnchor;
  anchor.position = Position3{1.5, -2.0, 2.75};
  anchor.antenna_delay_ticks = 32872;
  anchor.metadata = {{"site", "hall-3"}, {"mount", "ceiling"}};
  auto stored = store_->fleet().UpsertDevice(anchor);
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->created_ns, 1000);
  EXPECT_EQ(stored->updated_ns, 1000);

  Device tag;
  tag.id = "T0";
  tag.role = DeviceRole::kTag;
  ASSERT_TRUE(store_->fleet().UpsertDevice(tag).ok());

  // Update: created_ns stays, metadata is replaced whole, position can be cleared.
  now_ns_ = 2000;
  anchor.position.reset();
  anchor.metadata = {{"site", "hall-4"}};
  stored = store_->fleet().UpsertDevice(anchor);
  ASSERT_TRUE(stored.ok());
  EXPECT_EQ(stored->created_ns, 1000);
  EXPECT_EQ(stored->updated_ns, 2000);

  auto got = store_->fleet().GetDevice("A0");
  ASSERT_TRUE(got.ok()) << got.status();
  Device expected = anchor;
  expected.created_ns = 1000;
  expected.updated_ns = 2000;
  EXPECT_EQ(*got, expected);

  auto all = store_->fleet().ListDevices();
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), 2u);
  EXPECT_EQ((*all)[0].id, "A0");
  EXPECT_EQ((*all)[1].id, "T0");
  auto tags = store_->fleet().ListDevices(DeviceRole::kTag);
  ASSERT_EQ(tags->size(), 1u);
  EXPECT_EQ((*tags)[0].id, "T0");

  ASSERT_TRUE(store_->fleet().DeleteDevice("A0").ok());
  EXPECT_EQ(store_->fleet().GetDevice("A0").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->fleet().DeleteDevice("A0").code(), absl::StatusCode::kNotFound);
}

// Create and update check the device's presence in the writer's transaction: of several
// threads creating one id at once exactly one succeeds (a check before the write would let
// them all), and an update of a missing device creates nothing.
TEST_F(StorageFleetTest, CreateIsAtomicAndUpdateNeedsTheDevice) {
  constexpr int kThreads = 4, kIds = 20;
  std::atomic<int> created{0}, refused{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < kIds; ++k) {
        Device d;
        d.id = "D" + std::to_string(k);
        d.metadata = {{"by", std::to_string(t)}};
        absl::StatusOr<Device> result = store_->fleet().CreateDevice(d);
        if (result.ok()) {
          ++created;
        } else {
          EXPECT_EQ(result.status().code(), absl::StatusCode::kAlreadyExists) << result.status();
          EXPECT_THAT(result.status().message(), HasSubstr("use UpdateDevice"));
          ++refused;
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(created.load(), kIds);
  EXPECT_EQ(refused.load(), (kThreads - 1) * kIds);

  Device missing;
  missing.id = "GHOST";
  absl::StatusOr<Device> updated = store_->fleet().UpdateDevice(missing);
  ASSERT_FALSE(updated.ok());
  EXPECT_EQ(updated.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->fleet().GetDevice("GHOST").status().code(), absl::StatusCode::kNotFound);
  Device present;
  present.id = "D3";
  present.role = DeviceRole::kTag;
  updated = store_->fleet().UpdateDevice(present);
  ASSERT_TRUE(updated.ok()) << updated.status();
  EXPECT_EQ(updated->role, DeviceRole::kTag);
  EXPECT_TRUE(updated->metadata.empty()) << "replaced whole";
}

TEST_F(StorageFleetTest, DeletingADeviceKeepsItsSamples) {
  Device d;
  d.id = "A0";
  ASSERT_TRUE(store_->fleet().UpsertDevice(d).ok());
  ASSERT_TRUE(store_->Write({"gw-1", MakeSamples({"A0", "A1"}, 10, 1)}).ok());
  ASSERT_TRUE(store_->fleet().DeleteDevice("A0").ok());
  auto samples = store_->samples().ReadSamples({});
  ASSERT_TRUE(samples.ok());
  EXPECT_EQ(samples->size(), 10u);
  for (const RangingSample& s : *samples) {
    EXPECT_TRUE(s.initiator == "A0" || s.responder == "A0") << s.initiator << "->" << s.responder;
  }
}

TEST_F(StorageFleetTest, InvalidDevicesNameTheField) {
  Device d;
  EXPECT_EQ(store_->fleet().UpsertDevice(d).status().code(), absl::StatusCode::kInvalidArgument);
  d.id = "A0";
  d.position = Position3{0, std::nan(""), 0};
  EXPECT_THAT(store_->fleet().UpsertDevice(d).status().message(), HasSubstr("position.y_m"));
  d.position.reset();
  d.antenna_delay_ticks = -1;
  EXPECT_THAT(store_->fleet().UpsertDevice(d).status().message(),
              HasSubstr("antenna_delay_ticks = -1"));
  EXPECT_THAT(ParseDeviceRole("beacon").status().message(), HasSubstr("'beacon'"));
}

TEST_F(StorageFleetTest, GatewaysAreRegisteredByUpsertOrByTheirFirstBatch) {
  auto gw = store_->fleet().UpsertGateway("gw-1", "north wall");
  ASSERT_TRUE(gw.ok()) << gw.status();
  EXPECT_EQ(gw->created_ns, 1000);
  EXPECT_FALSE(gw->last_seen_ns.has_value());

  now_ns_ = 5000;
  ASSERT_TRUE(store_->Write({"gw-2", MakeSamples({"A0", "A1"}, 3, 1)}).ok());
  ASSERT_TRUE(store_->Write({"gw-1", MakeSamples({"A0", "A1"}, 3, 1)}).ok());
  auto list = store_->fleet().ListGateways();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[0], (Gateway{"gw-1", "north wall", 1000, 5000}));
  EXPECT_EQ((*list)[1], (Gateway{"gw-2", "", 5000, 5000}));
  EXPECT_EQ(store_->fleet().GetGateway("gw-3").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->fleet().UpsertGateway("", "x").status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace uwb::storage
