// IngestPolicy (server/ingest/ingest_policy.h): the batch checks that end a stream, and per
// sample what is kept (in order, stamped with the injected clock) and what is rejected with
// which field. The fleet registry is a real store on a temporary SQLite file.
#include "server/ingest/ingest_policy.h"

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/core/printable.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::ingest {
namespace {

using storage::test::MakeSample;
using storage::test::TempDir;
using ::testing::HasSubstr;

constexpr int64_t kNowNs = 1'717'200'000'000'000'000;  // 2024-06-01T00:00:00Z
constexpr int64_t kDayNs = 86'400'000'000'000;
constexpr int64_t kYear2000Ns = 946'684'800'000'000'000;

class IngestPolicyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    storage::StoreOptions options;
    options.path = dir_.File("uwb.db");
    options.durability = storage::Durability::kNormal;
    options.now_ns = [] { return kNowNs; };
    auto store = storage::Store::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = std::move(*store);
  }

  IngestPolicy Policy(PolicyOptions options = {}) {
    return IngestPolicy(store_->fleet(), options, [this] {
      ++clock_calls_;
      return clock_ns_;
    });
  }

  // A plausible sample at `time_ns` (1 s before the clock by default).
  static RangingSample Sample(const std::string& a, const std::string& b, uint64_t n,
                              std::optional<int64_t> time_ns = kNowNs - 1'000'000'000) {
    RangingSample s = MakeSample(a, b, 0, n + 1, "", n);
    s.time_ns = time_ns;
    return s;
  }

  void Register(const std::string& id) {
    Device device;
    device.id = id;
    ASSERT_TRUE(store_->fleet().UpsertDevice(device).ok()) << id;
  }

  TempDir dir_;
  std::unique_ptr<storage::Store> store_;
  int64_t clock_ns_ = kNowNs;
  int clock_calls_ = 0;
};

// --- CheckBatch -------------------------------------------------------------------------

TEST_F(IngestPolicyTest, CheckBatchAcceptsAValidGatewayUpToTheLimit) {
  const IngestPolicy policy = Policy();
  EXPECT_TRUE(policy.CheckBatch("gw-1", 1, 0).ok());
  EXPECT_TRUE(policy.CheckBatch("site_2.gw:3", 2, 10000).ok());
  EXPECT_TRUE(policy.CheckBatch(std::string(64, 'g'), 3, 1).ok());
}

TEST_F(IngestPolicyTest, CheckBatchRefusesBadGatewayIdsNamingTheBatch) {
  const IngestPolicy policy = Policy();
  struct Case {
    std::string id, named;
  } cases[] = {
      {"", "0 bytes"},
      {std::string(65, 'g'), "65 bytes"},
      {"gw 1", "contains ' '"},
      {"gw/1", "contains '/'"},
      {"gw-\xC3\xA9", "contains '\xC3\xA9'"},          // non-ASCII, named whole
      {"gw-\xE2\x82\xAC", "contains '\xE2\x82\xAC'"},  // 3 bytes
      {"gw\r1", "contains '\\r'"},
      {"gw\xFF", "contains '\\xFF'"},
  };
  for (const Case& c : cases) {
    const absl::Status status = policy.CheckBatch(c.id, 4711, 1);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << Printable(c.id);
    const std::string message(status.message());
    EXPECT_THAT(message, HasSubstr("batch 4711")) << message;
    EXPECT_THAT(message, HasSubstr("gateway_id")) << message;
    EXPECT_THAT(message, HasSubstr(c.named)) << message;
    EXPECT_TRUE(IsValidUtf8(message)) << Printable(message);
  }
}

TEST_F(IngestPolicyTest, CheckBatchRefusesTooManySamplesNamingTheLimit) {
  const absl::Status status = Policy().CheckBatch("gw-1", 17, 10001);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("batch 17"));
  EXPECT_THAT(status.message(), HasSubstr("10001"));
  EXPECT_THAT(status.message(), HasSubstr("at most 10000"));

  PolicyOptions small;
  small.max_samples_per_batch = 5;
  const IngestPolicy policy = Policy(small);
  EXPECT_TRUE(policy.CheckBatch("gw-1", 1, 5).ok());
  const absl::Status six = policy.CheckBatch("gw-1", 2, 6);
  EXPECT_EQ(six.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(six.message(), HasSubstr("batch 2 holds 6 samples; at most 5"));
}

// --- Prepare ----------------------------------------------------------------------------

TEST_F(IngestPolicyTest, KeepsValidSamplesInOrderAndRejectsEachInvalidOneByField) {
  std::vector<RangingSample> batch;
  std::vector<std::string> fields;  // expected per index, "" = kept
  auto add = [&](RangingSample s, const std::string& field) {
    batch.push_back(std::move(s));
    fields.push_back(field);
  };
  add(Sample("A0", "A1", 0), "");
  add(Sample("A0", "A0", 1), "responder");  // ranging with itself
  add(Sample("A1", "A2", 2), "");
  {
    RangingSample s = Sample("A0", "A1", 3);
    s.timestamps.final_rx = kTimestampMask + 1;  // 41 bits
    add(s, "final_rx");
  }
  {
    RangingSample s = Sample("A0", "A1", 4);
    s.timestamps.poll_tx = uint64_t{1} << 50;
    add(s, "poll_tx");
  }
  {
    RangingSample s = Sample("A0", "A1", 5);
    s.seq = kMaxGatewaySeq + 1;  // 2^62: the store's derived seqs
    add(s, "seq");
  }
  {
    RangingSample s = Sample("A0", "A1", 6);
    s.seq = kMaxGatewaySeq;  // the largest gateway seq is fine
    add(s, "");
  }
  add(Sample("A0", "A1", 7, kYear2000Ns - 1), "time_ns");
  add(Sample("A0", "A1", 8, kYear2000Ns), "");
  add(Sample("A0", "A1", 9, kNowNs + kDayNs), "");
  add(Sample("A0", "A1", 10, kNowNs + kDayNs + 1), "time_ns");
  add(Sample("A0", "A1", 11, 1'000'000'000), "time_ns");  // 1970
  for (double dbm : {std::nan(""), 51.0, -201.0, HUGE_VAL}) {
    RangingSample s = Sample("A0", "A1", 12 + batch.size());
    s.rx_power_dbm = dbm;
    add(s, "rx_power_dbm");
  }
  {
    RangingSample s = Sample("A0", "A1", 40);
    s.rx_power_dbm = std::nullopt;
    add(s, "");
  }
  {
    RangingSample s = Sample("A0", "A1", 41);
    s.timestamps.resp_tx = AddTicks(s.timestamps.poll_rx, 10);  // reply1 of 10 ticks
    add(s, "reply1");
  }
  add(Sample("A0", "bad id", 42), "responder");
  add(Sample("", "A1", 43), "initiator");
  add(Sample("A2", "A0", 44), "");

  const PreparedBatch out = Policy().Prepare("gw-1", batch, Sender{"op", ""});
  std::vector<RangingSample> expected_valid;
  std::vector<std::pair<uint32_t, std::string>> expected_rejected;
  for (size_t k = 0; k < batch.size(); ++k) {
    if (fields[k].empty()) {
      RangingSample s = batch[k];
      s.gateway = "gw-1";
      expected_valid.push_back(s);
    } else {
      expected_rejected.emplace_back(static_cast<uint32_t>(k), fields[k]);
    }
  }
  EXPECT_EQ(out.valid.gateway, "gw-1");
  EXPECT_EQ(out.valid.samples, expected_valid);  // in order, otherwise unchanged
  std::vector<std::pair<uint32_t, std::string>> rejected;
  for (const Rejection& r : out.rejections) {
    rejected.emplace_back(r.index, r.field);
    EXPECT_FALSE(r.reason.empty()) << r.index;
    EXPECT_TRUE(IsValidUtf8(r.reason)) << r.index << ": " << Printable(r.reason);
  }
  EXPECT_EQ(rejected, expected_rejected);
}

TEST_F(IngestPolicyTest, ReasonsSayWhatIsAccepted) {
  std::vector<RangingSample> batch = {Sample("A0", "A1", 0, kNowNs + 2 * kDayNs),
                                      Sample("A0", "A1", 1)};
  batch[1].seq = kMaxGatewaySeq + 1;
  const PreparedBatch out = Policy().Prepare("gw-1", batch, {});
  ASSERT_EQ(out.rejections.size(), 2u);
  EXPECT_THAT(out.rejections[0].reason, HasSubstr(std::to_string(kNowNs + 2 * kDayNs)));
  EXPECT_THAT(out.rejections[0].reason, HasSubstr(std::to_string(kNowNs + kDayNs)));
  EXPECT_THAT(out.rejections[0].reason, HasSubstr(std::to_string(kYear2000Ns)));
  EXPECT_THAT(out.rejections[1].reason, HasSubstr(std::to_string(kMaxGatewaySeq)));
}

TEST_F(IngestPolicyTest, FutureLimitFollowsTheInjectedClock) {
  const IngestPolicy policy = Policy();
  const std::vector<RangingSample> batch = {Sample("A0", "A1", 0, kNowNs + kDayNs + 5)};
  EXPECT_EQ(policy.Prepare("gw-1", batch, {}).rejections.size(), 1u);
  clock_ns_ = kNowNs + 5;  // the server's clock moved on: the same time is now fine
  EXPECT_EQ(policy.Prepare("gw-1", batch, {}).valid.samples.size(), 1u);
}

TEST_F(IngestPolicyTest, SamplesWithoutTimeGetTheInjectedClock) {
  clock_ns_ = kNowNs + 123;
  const std::vector<RangingSample> batch = {Sample("A0", "A1", 0, std::nullopt),
                                            Sample("A1", "A0", 1, kNowNs - 7),
                                            Sample("A0", "A2", 2, std::nullopt)};
  const PreparedBatch out = Policy().Prepare("gw-1", batch, {});
  EXPECT_TRUE(out.rejections.empty());
  ASSERT_EQ(out.valid.samples.size(), 3u);
  EXPECT_EQ(out.valid.samples[0].time_ns, kNowNs + 123);
  EXPECT_EQ(out.valid.samples[1].time_ns, kNowNs - 7);  // a gateway time is kept
  EXPECT_EQ(out.valid.samples[2].time_ns, kNowNs + 123);
  EXPECT_GE(clock_calls_, 1);
}

TEST_F(IngestPolicyTest, UnknownDevicesAreAcceptedByDefault) {
  const PreparedBatch out =
      Policy().Prepare("gw-1", {Sample("X0", "X1", 0), Sample("X1", "X2", 1)}, {});
  EXPECT_TRUE(out.rejections.empty());
  EXPECT_EQ(out.valid.samples.size(), 2u);
}

TEST_F(IngestPolicyTest, UnknownDevicesAreRejectedByFieldUntilRegistered) {
  Register("A0");
  PolicyOptions options;
  options.unknown_devices = UnknownDevicePolicy::kReject;
  const IngestPolicy policy = Policy(options);
  const std::vector<RangingSample> batch = {Sample("A0", "U1", 0), Sample("U1", "A0", 1),
                                            Sample("U1", "U2", 2), Sample("A0", "B0", 3)};
  PreparedBatch out = policy.Prepare("gw-1", batch, {});
  EXPECT_TRUE(out.valid.samples.empty());
  ASSERT_EQ(out.rejections.size(), 4u);
  EXPECT_EQ(out.rejections[0].field, "responder");
  EXPECT_THAT(out.rejections[0].reason, HasSubstr("'U1' is not registered"));
  EXPECT_EQ(out.rejections[1].field, "initiator");
  EXPECT_EQ(out.rejections[2].field, "initiator");
  EXPECT_EQ(out.rejections[3].field, "responder");
  EXPECT_THAT(out.rejections[3].reason, HasSubstr("'B0'"));
  for (uint32_t k = 0; k < 4; ++k) EXPECT_EQ(out.rejections[k].index, k);

  Register("U1");
  out = policy.Prepare("gw-1", batch, {});
  ASSERT_EQ(out.valid.samples.size(), 2u);  // A0-U1 and U1-A0 now pass
  EXPECT_EQ(out.valid.samples[0].seq, batch[0].seq);
  EXPECT_EQ(out.valid.samples[1].seq, batch[1].seq);
  ASSERT_EQ(out.rejections.size(), 2u);
  EXPECT_EQ(out.rejections[0].index, 2u);
  EXPECT_EQ(out.rejections[0].field, "responder");  // U2
  EXPECT_EQ(out.rejections[1].index, 3u);
}

TEST_F(IngestPolicyTest, BoundGatewayTokenCannotSendAsAnotherGateway) {
  const IngestPolicy policy = Policy();
  const std::vector<RangingSample> batch = {Sample("A0", "A1", 0), Sample("A1", "A2", 1),
                                            Sample("A0", "A0", 2)};
  const PreparedBatch out = policy.Prepare("gw-2", batch, Sender{"gw-1", "gw-1"});
  EXPECT_TRUE(out.valid.samples.empty());
  ASSERT_EQ(out.rejections.size(), batch.size());
  for (uint32_t k = 0; k < batch.size(); ++k) {
    EXPECT_EQ(out.rejections[k].index, k);
    EXPECT_EQ(out.rejections[k].field, "gateway_id");
    EXPECT_THAT(out.rejections[k].reason, HasSubstr("'gw-2'"));
    EXPECT_THAT(out.rejections[k].reason, HasSubstr("'gw-1'"));
  }
  // Its own gateway, and a token bound to none, send normally.
  EXPECT_EQ(policy.Prepare("gw-1", batch, Sender{"gw-1", "gw-1"}).valid.samples.size(), 2u);
  EXPECT_EQ(policy.Prepare("gw-2", batch, Sender{"operator@line3", ""}).valid.samples.size(), 2u);
}

TEST_F(IngestPolicyTest, EveryReasonIsValidUtf8WithControlsEscaped) {
  const std::vector<std::string> hostile = {"A\r0",
                                            "A\x1B[2J",
                                            "\xFF\xFE",
                                            "A\xC0\x80",
                                            "A\xED\xA0\x80",
                                            "A\xC2\x85",
                                            "\xC3\xA9" + std::string(70, 'x'),
                                            std::string(63, 'x') + "\xC3\xA9"};
  std::vector<RangingSample> batch;
  for (const std::string& id : hostile) {
    batch.push_back(Sample(id, "A1", batch.size()));
    batch.push_back(Sample("A1", id, batch.size()));
  }
  const PreparedBatch out = Policy().Prepare("gw-1", batch, {});
  EXPECT_TRUE(out.valid.samples.empty());
  ASSERT_EQ(out.rejections.size(), batch.size());
  for (const Rejection& r : out.rejections) {
    EXPECT_EQ(r.field, r.index % 2 == 0 ? "initiator" : "responder") << r.index;
    EXPECT_TRUE(IsValidUtf8(r.reason)) << r.index << ": " << Printable(r.reason);
    EXPECT_EQ(Printable(r.reason), r.reason) << "raw control in " << r.index;
  }
  // A hostile sender name and gateway id in the bound-gateway reason.
  const PreparedBatch bound =
      Policy().Prepare("gw\xFF\r", {Sample("A0", "A1", 0)}, Sender{"n\x1B\xC0", "gw-1"});
  ASSERT_EQ(bound.rejections.size(), 1u);
  EXPECT_TRUE(IsValidUtf8(bound.rejections[0].reason)) << Printable(bound.rejections[0].reason);
  EXPECT_EQ(Printable(bound.rejections[0].reason), bound.rejections[0].reason);
}

}  // namespace
}  // namespace uwb::ingest
