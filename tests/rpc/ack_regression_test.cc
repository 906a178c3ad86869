// Regressions: every ack after a stream's first once went into a buffer that still held the
// previous one, and gRPC aborted the whole server process on it for acks over 23 bytes (an ack
// with a rejection, or of a gateway id longer than ~10 characters). Fixed by clearing the buffer
// before each ack (IngestStream::Pump).
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

using test::ConnectionTo;
using test::JigSamples;
using test::SendAll;
using test::StartServer;
using test::TempDir;

TEST(AckRegressionTest, TwoBatchesOfAGatewayWithALongIdAreAcked) {
  TempDir dir("bugs-long-id");
  auto server = StartServer(dir);
  const client::IngestTotals totals = SendAll(ConnectionTo(*server, "").server, "",
                                              JigSamples(10, 1), "gateway-hall-7-north-001", 30);
  EXPECT_EQ(totals.batches_acked, 2);
  EXPECT_EQ(totals.accepted, 60);
}

// The client library sees rejections as final: it neither resends nor reconnects for them.
TEST(AckRegressionTest, RejectedSamplesNeverMakeTheClientResend) {
  TempDir dir("integrity-noresend");
  auto server = StartServer(dir);
  std::vector<RangingSample> samples = JigSamples(10, 7);  // 60
  for (size_t k = 0; k < samples.size(); k += 6) samples[k].seq = ~uint64_t{0} - k;
  for (size_t k = 1; k < samples.size(); k += 6) samples[k].time_ns = 1;
  const client::IngestTotals totals =
      SendAll(ConnectionTo(*server, "").server, "", samples, "gw-1", 20);
  EXPECT_EQ(totals.accepted, 40);
  EXPECT_EQ(totals.rejected, 20);
  EXPECT_EQ(totals.batches_acked, 3);
  EXPECT_EQ(totals.reconnects, 0);
  EXPECT_EQ(*server->store().samples().CountSamples(), 40);
}

}  // namespace
}  // namespace uwb
