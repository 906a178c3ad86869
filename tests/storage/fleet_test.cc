// The device and gateway registry.
#include "storage/fleet.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using ::testing::HasSubstr;
using testing::MakeSamples;
using testing::TempDir;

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
