#include "server/core/dw1000_time.h"

#include "gtest/gtest.h"

namespace uwb {
namespace {

TEST(Dw1000TimeTest, TickIsAbout15Picoseconds) {
  EXPECT_NEAR(kTickSeconds, 15.65e-12, 0.01e-12);
  EXPECT_NEAR(TicksToMeters(1.0), 4.69e-3, 0.01e-3);
  EXPECT_NEAR(TicksToSeconds(static_cast<double>(kTimestampModulus)), 17.2, 0.05);
}

TEST(Dw1000TimeTest, IntervalWithoutWrap) { EXPECT_EQ(IntervalTicks(1000, 1500), 500); }

TEST(Dw1000TimeTest, IntervalAcrossWrap) {
  const uint64_t start = kTimestampMask - 99;  // 100 ticks before the wrap
  EXPECT_EQ(IntervalTicks(start, 400), 500);
  EXPECT_EQ(IntervalTicks(kTimestampMask, 0), 1);
}

TEST(Dw1000TimeTest, EndBeforeStartLooksLikeSeventeenSeconds) {
  EXPECT_EQ(IntervalTicks(1500, 1000), static_cast<int64_t>(kTimestampModulus) - 500);
}

TEST(Dw1000TimeTest, AddTicksWrapsBothWays) {
  EXPECT_EQ(AddTicks(kTimestampMask, 1), 0u);
  EXPECT_EQ(AddTicks(0, -1), kTimestampMask);
  EXPECT_EQ(IntervalTicks(kTimestampMask - 5, AddTicks(kTimestampMask - 5, 123456)), 123456);
}

TEST(Dw1000TimeTest, IsTimestampChecks40Bits) {
  EXPECT_TRUE(IsTimestamp(kTimestampMask));
  EXPECT_FALSE(IsTimestamp(kTimestampModulus));
}

TEST(Dw1000TimeTest, MetersAndTicksAreInverse) {
  EXPECT_NEAR(TicksToMeters(MetersToTicks(2.0)), 2.0, 1e-12);
  EXPECT_NEAR(kSpeedOfLightAirMps, 299792458.0 / 1.00027, 1e-6);
  EXPECT_NEAR(TicksToMeters(100.0, kSpeedOfLightVacuumMps) / TicksToMeters(100.0), 1.00027, 1e-12);
}

}  // namespace
}  // namespace uwb
