// What ingest keeps and what it refuses, end to end through a real server into a real SQLite
// file: a gateway that restarts its seq numbering loses nothing (and is warned about), samples
// with out-of-range seqs or implausible times are rejected one by one without stalling the
// stream, and a named gateway token may only send as its own gateway.
#include <chrono>
#include <cstdint>
#include <fstream>
#include <limits>
#include <map>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "server/core/printable.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

using std::chrono::seconds;
using test::BatchOf;
using test::ConnectionTo;
using test::JigSamples;
using test::RawIngest;
using test::SendAll;
using test::StartServer;
using test::TempDir;

int64_t StoredCount(UwbServer& server) {
  absl::StatusOr<int64_t> count = server.store().samples().CountSamples();
  EXPECT_TRUE(count.ok()) << count.status();
  return count.ok() ? *count : -1;
}

int64_t UnixNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::vector<RangingSample> WithoutSeqs(std::vector<RangingSample> samples) {
  for (RangingSample& s : samples) s.seq.reset();
  return samples;
}

// --- 1. A restarted gateway ------------------------------------------------------------------

TEST(IngestIntegrityTest, RestartedGatewayNumberingIsStoredAndCountedAsReusedSeq) {
  TempDir dir("integrity-reboot");
  auto server = StartServer(dir);
  const std::vector<RangingSample> before = JigSamples(50, 1);  // seqs 1..300
  const std::vector<RangingSample> after = JigSamples(20, 2);   // other exchanges, seqs 1..120
  ASSERT_EQ(after.back().seq, 120u);

  const client::IngestTotals first = SendAll(ConnectionTo(*server, "").server, "", before);
  EXPECT_EQ(first.accepted, 300);
  EXPECT_EQ(first.reused_seq, 0);

  const client::IngestTotals rebooted =
      SendAll(ConnectionTo(*server, "").server, "", after, "gw-1", 50);
  EXPECT_EQ(rebooted.accepted, 120) << "a reused seq with other content is a new exchange";
  EXPECT_EQ(rebooted.duplicates, 0);
  EXPECT_EQ(rebooted.reused_seq, 120);
  EXPECT_EQ(StoredCount(*server), 420);

  const client::IngestTotals resent =
      SendAll(ConnectionTo(*server, "").server, "", after, "gw-1", 50);
  EXPECT_EQ(resent.accepted, 0);
  EXPECT_EQ(resent.duplicates, 120) << "the rebooted set, resent, is stored once";
  EXPECT_EQ(resent.reused_seq, 0) << "duplicates are not new uses of a seq";
  EXPECT_EQ(StoredCount(*server), 420);

  // The same numbering under another gateway name is not a reuse.
  const client::IngestTotals other = SendAll(ConnectionTo(*server, "").server, "", after, "gw-2");
  EXPECT_EQ(other.accepted, 120);
  EXPECT_EQ(other.reused_seq, 0);
}

TEST(IngestIntegrityTest, SeqlessLogsUnderOneGatewayAreAllStoredAndResendsAreDuplicates) {
  TempDir dir("integrity-seqless");
  auto server = StartServer(dir);
  const std::vector<RangingSample> log_a = WithoutSeqs(JigSamples(30, 3));
  const std::vector<RangingSample> log_b = WithoutSeqs(JigSamples(30, 4));

  const client::IngestTotals a = SendAll(ConnectionTo(*server, "").server, "", log_a);
  const client::IngestTotals b = SendAll(ConnectionTo(*server, "").server, "", log_b);
  EXPECT_EQ(a.accepted, 180);
  EXPECT_EQ(b.accepted, 180) << "other exchanges: their derived seqs differ";
  EXPECT_EQ(a.reused_seq + b.reused_seq, 0) << "a derived seq says nothing of the numbering";
  EXPECT_EQ(StoredCount(*server), 360);

  const client::IngestTotals again = SendAll(ConnectionTo(*server, "").server, "", log_a);
  EXPECT_EQ(again.accepted, 0);
  EXPECT_EQ(again.duplicates, 180);
  EXPECT_EQ(again.reused_seq, 0);
  EXPECT_EQ(StoredCount(*server), 360);
}

// The warning only the binary's log shows: once per stream, at level warn, naming the gateway.
TEST(IngestIntegrityTest, RestartedGatewayNumberingIsLoggedAsAWarning) {
  TempDir dir("integrity-reboot-log");
  const std::string listen = absl::StrCat("127.0.0.1:", test::FreeLoopbackPort());
  test::ServerProcess server(
      {"--listen", listen, "--db", (dir.path() / "uwb.db").string(), "--insecure-no-auth"},
      dir.path() / "server.log");
  ASSERT_TRUE(server.WaitForLog("event=server.started", seconds(20))) << server.Log();

  EXPECT_EQ(SendAll(listen, "", JigSamples(50, 1)).reused_seq, 0);
  EXPECT_TRUE(test::LinesWith(server.Log(), {"event=ingest.seq_reused"}).empty()) << server.Log();
  const client::IngestTotals rebooted = SendAll(listen, "", JigSamples(20, 2), "gw-1", 50);
  EXPECT_EQ(rebooted.accepted, 120);
  EXPECT_EQ(rebooted.reused_seq, 120);
  ASSERT_TRUE(server.WaitForLog("reused_seq=120", seconds(20))) << server.Log();
  const std::string log = server.Log();
  EXPECT_EQ(test::LinesWith(log, {"level=warn", "event=ingest.seq_reused", "gateway=gw-1"}).size(),
            1u)
      << log;
  EXPECT_EQ(test::LinesWith(
                log, {"level=warn", "event=ingest.stream_end", "gateway=gw-1", "reused_seq=120"})
                .size(),
            1u)
      << log;
}

// --- 2. Per-sample validation ----------------------------------------------------------------

TEST(IngestIntegrityTest, OutOfRangeSeqsAndImplausibleTimesAreRejectedOneByOne) {
  TempDir dir("integrity-ranges");
  auto server = StartServer(dir);
  std::vector<RangingSample> samples = JigSamples(2, 5);  // 12 valid samples
  constexpr uint64_t kMaxSeq = (uint64_t{1} << 62) - 1;
  samples[1].seq = kMaxSeq + 1;                                           // 2^62
  samples[3].seq = std::numeric_limits<uint64_t>::max();                  // UINT64_MAX
  samples[5].time_ns = 1;                                                 // 1970
  samples[7].time_ns = UnixNowNs() + int64_t{7 * 86400} * 1'000'000'000;  // a week ahead
  samples[9].seq = kMaxSeq;  // the largest accepted seq: stored
  const std::map<uint32_t, std::string> want = {
      {1, "seq"}, {3, "seq"}, {5, "time_ns"}, {7, "time_ns"}};

  RawIngest stream(server->port(), "");
  ASSERT_TRUE(stream.Write(BatchOf("gw-1", 1, samples)));
  const std::optional<v1::BatchAck> ack = stream.Read();
  ASSERT_TRUE(ack.has_value()) << stream.Finish().error_message();
  EXPECT_EQ(ack->accepted(), 8u);
  EXPECT_EQ(ack->rejected(), 4u);
  ASSERT_EQ(ack->rejections_size(), 4);
  for (const v1::SampleRejection& r : ack->rejections()) {
    ASSERT_TRUE(want.count(r.index())) << "sample " << r.index() << " rejected: " << r.reason();
    EXPECT_EQ(r.field(), want.at(r.index())) << r.reason();
    EXPECT_TRUE(IsValidUtf8(r.reason()));
    if (r.field() == "seq") {
      EXPECT_NE(r.reason().find("2^62 - 1"), std::string::npos) << r.reason();
      EXPECT_NE(r.reason().find(absl::StrCat(kMaxSeq)), std::string::npos) << r.reason();
    } else {
      EXPECT_NE(r.reason().find("2000-01-01 to a day ahead"), std::string::npos) << r.reason();
    }
  }
  // The stream goes on: a later batch on the same stream is acknowledged.
  ASSERT_TRUE(stream.Write(BatchOf("gw-1", 2, JigSamples(1, 6))));
  const std::optional<v1::BatchAck> next = stream.Read();
  ASSERT_TRUE(next.has_value()) << stream.Finish().error_message();
  EXPECT_EQ(next->batch_seq(), 2u);
  EXPECT_EQ(next->accepted() + next->duplicates(), 6u);
  const grpc::Status status = stream.Finish();
  EXPECT_TRUE(status.ok()) << status.error_message();

  // Exactly the valid ones are stored, the largest seq included.
  absl::StatusOr<std::vector<RangingSample>> stored =
      server->store().samples().ReadSamples(storage::SampleQuery{});
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->size(), 8u + next->accepted());
  int with_max_seq = 0;
  for (const RangingSample& s : *stored) with_max_seq += s.seq == kMaxSeq;
  EXPECT_EQ(with_max_seq, 1);
}

// RejectedSamplesNeverMakeTheClientResend is in known_bugs_test.cc: its second ack aborts the
// server today.

// --- 8. Named gateway tokens -----------------------------------------------------------------

constexpr char kNamedGatewayToken[] = "gateway-A-token-0123456789";

TEST(IngestIntegrityTest, ANamedGatewayTokenSendsOnlyAsItsOwnGateway) {
  TempDir dir("integrity-named");
  const std::filesystem::path tokens = dir.path() / "tokens.txt";
  std::ofstream(tokens) << "gateway " << kNamedGatewayToken << " gw-A\n"
                        << "gateway " << test::kGatewayToken << "\n"
                        << "operator " << test::kOperatorToken << " ops\n";
  std::filesystem::permissions(
      tokens, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  absl::StatusOr<edge::Authorizer> auth = edge::Authorizer::FromFile(tokens.string());
  ASSERT_TRUE(auth.ok()) << auth.status();
  ServerConfig config;
  config.auth = *auth;
  auto server = StartServer(dir, config);
  const std::vector<RangingSample> samples = JigSamples(2, 8);  // 12

  EXPECT_EQ(SendAll(ConnectionTo(*server, "").server, kNamedGatewayToken, samples, "gw-A").accepted,
            12);

  RawIngest stream(server->port(), kNamedGatewayToken);
  ASSERT_TRUE(stream.Write(BatchOf("gw-B", 1, JigSamples(2, 9))));
  const std::optional<v1::BatchAck> ack = stream.Read();
  ASSERT_TRUE(ack.has_value()) << stream.Finish().error_message();
  EXPECT_EQ(ack->accepted(), 0u);
  EXPECT_EQ(ack->rejected(), 12u);
  ASSERT_EQ(ack->rejections_size(), 12);
  for (const v1::SampleRejection& r : ack->rejections()) {
    EXPECT_EQ(r.field(), "gateway_id");
    EXPECT_NE(r.reason().find("'gw-A'"), std::string::npos) << r.reason();
    EXPECT_NE(r.reason().find("'gw-B'"), std::string::npos) << r.reason();
  }
  EXPECT_TRUE(stream.Finish().ok());

  // Operators and unnamed gateway tokens may send as any gateway.
  EXPECT_EQ(
      SendAll(ConnectionTo(*server, "").server, test::kOperatorToken, samples, "gw-B").accepted,
      12);
  EXPECT_EQ(
      SendAll(ConnectionTo(*server, "").server, test::kGatewayToken, samples, "gw-C").accepted, 12);
  EXPECT_EQ(StoredCount(*server), 36) << "nothing of gw-B's batch sent with gw-A's token";
}

}  // namespace
}  // namespace uwb
