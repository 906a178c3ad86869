// Product bugs these tests found, kept here DISABLED_ until the product is fixed (run them with
// --gtest_also_run_disabled_tests). Each names the bug; delete the prefix with the fix.
//
// BUG: IngestStream::Pump (server/rpc/ingest_service.cc) serializes each ack into the same
// `write_buf_` without clearing it after the previous write. gRPC's ProtoBufferWriter asserts
// that the buffer is empty ("assertion failed: !byte_buffer->Valid()", proto_buffer_writer.h:65)
// and aborts the whole server process. Acks of at most GRPC_SLICE_INLINED_SIZE (23) bytes take
// another path that swaps the buffer, so only an ack that is not the stream's first and is
// longer than that aborts: one with a rejection, or any ack of a gateway id longer than ~10
// characters. Fix: write_buf_.Clear() before Serialize (or in OnWriteDone).
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

using testing::JigSamples;
using testing::SendAll;
using testing::StartServer;
using testing::TempDir;

std::string Address(const rpc::UwbServer& server) {
  return absl::StrCat("127.0.0.1:", server.port());
}

// BUG: the second ack of a gateway with a 24-character id aborts the server.
TEST(KnownBugsTest, DISABLED_TwoBatchesOfAGatewayWithALongIdAreAcked) {
  TempDir dir("bugs-long-id");
  auto server = StartServer(dir);
  const client::IngestTotals totals =
      SendAll(Address(*server), "", JigSamples(10, 1), "gateway-hall-7-north-001", 30);
  EXPECT_EQ(totals.batches_acked, 2);
  EXPECT_EQ(totals.accepted, 60);
}

// The client library sees rejections as final: it neither resends nor reconnects for them.
// BUG: the second ack (it holds rejections) aborts the server.
TEST(KnownBugsTest, DISABLED_RejectedSamplesNeverMakeTheClientResend) {
  TempDir dir("integrity-noresend");
  auto server = StartServer(dir);
  std::vector<RangingSample> samples = JigSamples(10, 7);  // 60
  for (size_t k = 0; k < samples.size(); k += 6) samples[k].seq = ~uint64_t{0} - k;
  for (size_t k = 1; k < samples.size(); k += 6) samples[k].time_ns = 1;
  const client::IngestTotals totals = SendAll(Address(*server), "", samples, "gw-1", 20);
  EXPECT_EQ(totals.accepted, 40);
  EXPECT_EQ(totals.rejected, 20);
  EXPECT_EQ(totals.batches_acked, 3);
  EXPECT_EQ(totals.reconnects, 0);
  EXPECT_EQ(*server->store().samples().CountSamples(), 40);
}

}  // namespace
}  // namespace uwb
