#include "client/cli_time.h"

#include "gtest/gtest.h"

namespace uwb::client {
namespace {

constexpr int64_t kDec13 = 1765584000LL * 1000000000LL;  // 2025-12-13T00:00:00Z

TEST(CliTimeTest, UnixNsAndRfc3339Forms) {
  EXPECT_EQ(*ParseTimeNs("--from", "0"), 0);
  EXPECT_EQ(*ParseTimeNs("--from", "1765584000000000000"), kDec13);
  EXPECT_EQ(*ParseTimeNs("--from", "2025-12-13"), kDec13);
  EXPECT_EQ(*ParseTimeNs("--from", "2025-12-13T08:00Z"), kDec13 + 8 * 3600'000000000LL);
  EXPECT_EQ(*ParseTimeNs("--from", "2025-12-13T08:00:00.5+01:00"),
            kDec13 + 7 * 3600'000000000LL + 500000000);
}

TEST(CliTimeTest, BadTimesNameTheFlagAndTheForms) {
  for (const char* bad : {"yesterday", "-5", "2025-13-40", "1969-12-31", ""}) {
    absl::StatusOr<int64_t> t = ParseTimeNs("--to", bad);
    ASSERT_FALSE(t.ok()) << bad;
    EXPECT_EQ(t.status().message().rfind(std::string("--to: '") + bad + "' is not accepted", 0), 0u)
        << t.status();
  }
}

TEST(CliTimeTest, DurationsAreBeforeNow) {
  EXPECT_EQ(*ParseAgoNs("--since", "10m", kDec13), kDec13 - 600'000000000LL);
  EXPECT_EQ(*ParseAgoNs("--since", "1h30m", kDec13), kDec13 - 5400'000000000LL);
  EXPECT_EQ(*ParseAgoNs("--since", "1000h", 5), 0);  // clamped at the epoch
  EXPECT_FALSE(ParseAgoNs("--since", "-5m", kDec13).ok());
  EXPECT_FALSE(ParseAgoNs("--since", "10", kDec13).ok());
  EXPECT_FALSE(ParseAgoNs("--since", "inf", kDec13).ok());
}

TEST(CliTimeTest, FormatsUtcWithMilliseconds) {
  EXPECT_EQ(FormatTimeNs(kDec13 + 123456789), "2025-12-13T00:00:00.123Z");
  EXPECT_EQ(FormatTimeNs(0), "-");
}

}  // namespace
}  // namespace uwb::client
