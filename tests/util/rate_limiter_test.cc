#include "server/util/rate_limiter.h"

#include "gtest/gtest.h"

namespace uwb {
namespace {

TEST(LogRateLimiterTest, OneLinePerKeyPerIntervalWithTheCountLeftOut) {
  std::chrono::steady_clock::time_point now{};
  LogRateLimiter limiter(std::chrono::seconds(1), [&] { return now; });

  EXPECT_EQ(limiter.Admit("unknown_token"), 0);
  EXPECT_EQ(limiter.Admit("unknown_token"), std::nullopt);
  EXPECT_EQ(limiter.Admit("unknown_token"), std::nullopt);
  EXPECT_EQ(limiter.Admit("no_credentials"), 0) << "keys are limited separately";

  now += std::chrono::milliseconds(999);
  EXPECT_EQ(limiter.Admit("unknown_token"), std::nullopt);
  now += std::chrono::milliseconds(1);
  EXPECT_EQ(limiter.Admit("unknown_token"), 3) << "the three left out are reported";
  EXPECT_EQ(limiter.Admit("unknown_token"), std::nullopt);

  now += std::chrono::seconds(5);
  EXPECT_EQ(limiter.Admit("unknown_token"), 1);
  EXPECT_EQ(limiter.Admit("no_credentials"), 0);
}

}  // namespace
}  // namespace uwb
