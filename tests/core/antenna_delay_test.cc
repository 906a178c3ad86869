#include "server/core/antenna_delay.h"

#include "gtest/gtest.h"
#include "server/core/dw1000_time.h"

namespace uwb {
namespace {

TEST(AntennaDelayTest, RegisterIsHalfTheTotal) {
  EXPECT_EQ(AntennaDelayRegister(kDefaultTotalDelayTicks), kDefaultAntennaDelayRegister);
  EXPECT_EQ(AntennaDelayRegister(32900.0), 16450);
  EXPECT_EQ(AntennaDelayRegister(32901.2), 16451);  // 16450.6 rounds up
  EXPECT_DOUBLE_EQ(TotalDelayFromRegister(16436), 32872.0);
}

TEST(AntennaDelayTest, RegisterIsClampedTo16Bits) {
  EXPECT_EQ(AntennaDelayRegister(-10.0), 0);
  EXPECT_EQ(AntennaDelayRegister(200000.0), 65535);
}

TEST(AntennaDelayTest, UncalibratedRangeIsAbout154Metres) {
  // Registers at 0: a pair with default delays ranges c * T_dAB / 2 too long.
  const double pair_delay = 2 * kDefaultTotalDelayTicks;
  EXPECT_NEAR(TicksToMeters(pair_delay / 2), 154.2, 0.1);
}

}  // namespace
}  // namespace uwb
