// A slow gateway's partial batch is sent after GatewayOptions::linger instead of waiting to fill
// (issue 10: a 20-tag site waited ~300 ms for batches of 500), against a real in-process server;
// with linger off the same samples wait for Flush.
#include <chrono>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "client/gateway_stream.h"
#include "gtest/gtest.h"
#include "tests/live/tag_exchanges.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

// Polls until `done` or 60 s (the deadline only ends a hang; no timing is asserted).
bool Eventually(const std::function<bool()>& done) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return false;
}

TEST(GatewayLingerTest, APartialBatchIsSentAfterTheLingerWithoutFlush) {
  test::TempDir dir("linger");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  client::GatewayOptions options;
  options.gateway_id = "gw-slow";
  // Long enough that three Adds in a row always come within it (they take microseconds; the
  // batching below is only asserted when they did), short enough to keep the test quick.
  options.linger = std::chrono::milliseconds(1000);
  std::mutex mu;
  std::vector<std::vector<int64_t>> acked;  // the tags of each acknowledged batch
  std::vector<std::chrono::steady_clock::time_point> acked_at;
  options.on_acked = [&](const std::vector<int64_t>& tags) {
    std::lock_guard lock(mu);
    acked.push_back(tags);
    acked_at.push_back(std::chrono::steady_clock::now());
  };
  client::GatewayStream stream(test::ConnectionTo(*server, test::kGatewayToken), options);
  const auto first_add = std::chrono::steady_clock::now();
  for (int k = 0; k < 3; ++k) {
    ASSERT_TRUE(stream.Add(live::test::Exchange("T0", "A0", 1.0 + k * 0.1, 3.0), 10 + k).ok());
  }
  // The batch's linger started inside the first Add, so it cannot have run out before this.
  const bool adds_within_linger = std::chrono::steady_clock::now() - first_add < options.linger;
  ASSERT_TRUE(Eventually([&] { return stream.totals().samples_acked == 3; }))
      << "acked " << stream.totals().samples_acked << " of 3 without Flush";
  {
    std::lock_guard lock(mu);
    ASSERT_FALSE(acked_at.empty());
    EXPECT_GE(acked_at.front() - first_add, options.linger) << "sent before its linger was over";
  }
  if (!adds_within_linger) {
    GTEST_SKIP() << "the machine stalled for the whole linger between two Adds: the batch was "
                    "rightly split, so the batching is not checked this run";
  }
  EXPECT_EQ(stream.totals().batches_acked, 1);
  // Later samples go in a batch of their own, again without Flush.
  ASSERT_TRUE(stream.Add(live::test::Exchange("T0", "A0", 2.0, 3.0), 13).ok());
  ASSERT_TRUE(Eventually([&] { return stream.totals().samples_acked == 4; }));
  EXPECT_EQ(stream.totals().batches_acked, 2);
  EXPECT_TRUE(stream.Close().ok());
  std::lock_guard lock(mu);
  EXPECT_EQ(acked, (std::vector<std::vector<int64_t>>{{10, 11, 12}, {13}}))
      << "on_acked names each committed batch's samples";
}

TEST(GatewayLingerTest, WithoutLingerAPartialBatchWaitsForFlush) {
  test::TempDir dir("no-linger");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  client::GatewayOptions options;
  options.gateway_id = "gw-slow";
  options.linger = std::chrono::milliseconds(0);
  client::GatewayStream stream(test::ConnectionTo(*server, test::kGatewayToken), options);
  ASSERT_TRUE(stream.Add(live::test::Exchange("T0", "A0", 1.0, 3.0)).ok());
  // Gives a wrongly sent batch time to be acknowledged. Nothing here depends on the machine's
  // speed: with linger off nothing is sent, however long this takes.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(stream.totals().samples_acked, 0);
  ASSERT_TRUE(stream.Flush().ok());
  EXPECT_EQ(stream.totals().samples_acked, 1);
  EXPECT_TRUE(stream.Close().ok());
}

}  // namespace
}  // namespace uwb
