#include "server/core/ds_twr.h"

#include <cmath>
#include <random>

#include "gtest/gtest.h"

namespace uwb {
namespace {

__extension__ typedef __int128 Int128;  // GCC's 128-bit integer, exempt from -Wpedantic

// Exact ADS-TWR in 128-bit integers, the reference the double formulation must match.
double ExactAdsTofTicks(const DsTwrIntervals& i) {
  const Int128 num =
      static_cast<Int128>(i.round1) * i.round2 - static_cast<Int128>(i.reply1) * i.reply2;
  const Int128 den = static_cast<Int128>(i.round1) + i.round2 + i.reply1 + i.reply2;
  const Int128 q = num / den;
  const Int128 r = num % den;
  return static_cast<double>(q) + static_cast<double>(r) / static_cast<double>(den);
}

// The continuous-time model of one exchange: true flight time `tof`, pair delay `d` (ticks of
// true time), replies programmed on each device's clock, clocks at (1 + ppm * 1e-6). Rounded to
// whole ticks, like the chip.
DsTwrIntervals ModelIntervals(double tof, double d, double reply1_b, double reply2_a, double ppm_a,
                              double ppm_b) {
  const double ka = 1 + ppm_a * 1e-6, kb = 1 + ppm_b * 1e-6;
  const double reply1_true = reply1_b / kb, reply2_true = reply2_a / ka;
  DsTwrIntervals i;
  i.reply1 = std::llround(reply1_b);
  i.reply2 = std::llround(reply2_a);
  i.round1 = std::llround(ka * (reply1_true + 2 * tof + d));
  i.round2 = std::llround(kb * (reply2_true + 2 * tof + d));
  return i;
}

TEST(DsTwrTest, IntervalsFollowTheDesignConventions) {
  const DsTwrTimestamps t{.poll_tx = 1000,
                          .poll_rx = 50000,
                          .resp_tx = 70000,
                          .resp_rx = 21200,
                          .final_tx = 31200,
                          .final_rx = 80200};
  const DsTwrIntervals i = ComputeIntervals(t);
  EXPECT_EQ(i.round1, 20200);  // resp_rx - poll_tx
  EXPECT_EQ(i.reply1, 20000);  // resp_tx - poll_rx
  EXPECT_EQ(i.round2, 10200);  // final_rx - resp_tx
  EXPECT_EQ(i.reply2, 10000);  // final_tx - resp_rx
}

TEST(DsTwrTest, IntervalsAcrossTheInitiatorsWrap) {
  const uint64_t near_wrap = kTimestampMask - 10000;
  const DsTwrTimestamps t{.poll_tx = near_wrap,
                          .poll_rx = 5,
                          .resp_tx = 20005,
                          .resp_rx = AddTicks(near_wrap, 20200),
                          .final_tx = AddTicks(near_wrap, 30200),
                          .final_rx = 30205};
  const DsTwrIntervals i = ComputeIntervals(t);
  EXPECT_EQ(i.round1, 20200);
  EXPECT_EQ(i.reply2, 10000);
  EXPECT_EQ(i.round2, 10200);
}

TEST(DsTwrTest, AllEstimatorsExactWithoutDrift) {
  // R = P + X exactly: every estimator returns X / 2.
  const DsTwrIntervals i{.round1 = 19200000 + 66000,
                         .reply1 = 19200000,
                         .round2 = 32000000 + 66000,
                         .reply2 = 32000000};
  EXPECT_DOUBLE_EQ(AdsTofTicks(i), 33000.0);
  EXPECT_DOUBLE_EQ(SdsTofTicks(i), 33000.0);
  EXPECT_DOUBLE_EQ(SsTofTicks(i), 33000.0);
}

TEST(DsTwrTest, AdsCancelsDriftWhereSdsCannot) {
  // +-20 ppm crystals, replies of 300 us and 500 us (asymmetric), 10 m, typical delays.
  const double tof = MetersToTicks(10.0), d = 65744;
  const double reply1 = SecondsToTicks(300e-6), reply2 = SecondsToTicks(500e-6);
  const DsTwrIntervals i = ModelIntervals(tof, d, reply1, reply2, +20, -20);
  const double truth = tof + d / 2;
  const double ads_error = AdsTofTicks(i) - truth;
  const double sds_error = SdsTofTicks(i) - truth;
  const double ss_error = SsTofTicks(i) - truth;
  // ADS: only the second-order term (mean offset 0 ppm here) and rounding remain.
  EXPECT_LT(std::abs(ads_error), 1.0) << "ADS error " << ads_error << " ticks";
  // SDS: (e_a - e_b) (P1 - P2) / 4 = 40e-6 * -200 us / 4 = -128 ticks = -60 cm.
  EXPECT_NEAR(sds_error, -127.8, 1.5) << "SDS error " << sds_error << " ticks";
  EXPECT_GT(std::abs(sds_error), 100 * std::abs(ads_error));
  // SS-TWR: (e_a - e_b) * reply1 / 2 = 40e-6 * 300 us / 2 -> ~383 ticks.
  EXPECT_NEAR(ss_error, 383.4, 2.0);
}

TEST(DsTwrTest, AdsResidualScalesWithTheMeanCrystalOffset) {
  // Both at +20 ppm: ADS measures (tof + d/2) * (1 + 20e-6): 0.66 ticks at 2 m uncalibrated.
  const double tof = MetersToTicks(2.0), d = 65744;
  const DsTwrIntervals i =
      ModelIntervals(tof, d, SecondsToTicks(300e-6), SecondsToTicks(500e-6), 20, 20);
  EXPECT_NEAR(AdsTofTicks(i) - (tof + d / 2), 20e-6 * (tof + d / 2), 0.6);
}

TEST(DsTwrTest, LongRepliesUpToOneSecondStayExact) {
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int64_t> reply(SecondsToTicks(100e-6), SecondsToTicks(1.0));
  std::uniform_int_distribution<int64_t> excess(-3000000, 3000000);
  double worst = 0;
  for (int k = 0; k < 20000; ++k) {
    DsTwrIntervals i;
    i.reply1 = reply(rng);
    i.reply2 = reply(rng);
    i.round1 = i.reply1 + 66000 + excess(rng);
    i.round2 = i.reply2 + 66000 + excess(rng);
    worst = std::max(worst, std::abs(AdsTofTicks(i) - ExactAdsTofTicks(i)));
  }
  // Direct double products (~4e21) would be off by ~1e5 ticks^2 / 1e11 ~ 1e-6 at best and
  // int64 products overflow; the difference form stays far below that.
  EXPECT_LT(worst, 1e-7) << "worst deviation from exact 128-bit ADS: " << worst << " ticks";
}

TEST(DsTwrTest, DelayCorrectedAdsEqualsRawMinusHalfThePairDelay) {
  // Eq. (9) under the delay model R = P + T_dAB + 2 ToF, over many random exchanges.
  std::mt19937_64 rng(11);
  std::uniform_int_distribution<int64_t> reply(SecondsToTicks(100e-6), SecondsToTicks(1.0));
  std::uniform_int_distribution<int64_t> tof2(0, 2 * 213000);  // up to 1 km
  std::uniform_int_distribution<int64_t> delay(60000, 70000);  // pair sums T_dA + T_dB
  for (int k = 0; k < 10000; ++k) {
    const int64_t d = delay(rng), two_tof = tof2(rng);
    DsTwrIntervals i;
    i.reply1 = reply(rng);
    i.reply2 = reply(rng);
    i.round1 = i.reply1 + d + two_tof;
    i.round2 = i.reply2 + d + two_tof;
    const double eq9 = DelayCorrectedAdsTofTicks(i, static_cast<double>(d));
    ASSERT_NEAR(eq9, AdsTofTicks(i) - d / 2.0, 1e-6) << "exchange " << k;
    ASSERT_NEAR(eq9, two_tof / 2.0, 1e-6) << "exchange " << k;
  }
}

TEST(DsTwrTest, DelayCorrectedAdsWithDriftStaysWithinTheFirstOrderResidual) {
  // With drift the two forms are no longer identical (they agree only in the drift-free model),
  // but both stay within the ppm x (ToF + T_dAB / 2) residual of the truth.
  const double tof = MetersToTicks(5.0), d = 65744;
  const DsTwrIntervals i =
      ModelIntervals(tof, d, SecondsToTicks(250e-6), SecondsToTicks(700e-6), 17, -9);
  EXPECT_NEAR(DelayCorrectedAdsTofTicks(i, d), tof, 1.0);
  EXPECT_NEAR(AdsTofTicks(i) - d / 2, tof, 1.0);
  EXPECT_NEAR(DelayCorrectedAdsTofTicks(i, d), AdsTofTicks(i) - d / 2, 0.5);
}

TEST(DsTwrTest, PlausibleExchangePasses) {
  const DsTwrIntervals i = ModelIntervals(MetersToTicks(2), 65744, SecondsToTicks(300e-6),
                                          SecondsToTicks(500e-6), 20, -20);
  EXPECT_TRUE(ValidateIntervals(i).ok()) << ValidateIntervals(i);
}

TEST(DsTwrTest, OneSecondReplyWithDriftPasses) {
  // A 1 s reply at 40 ppm relative drift makes round shorter than reply; that is physical.
  const DsTwrIntervals i = ModelIntervals(MetersToTicks(2), 65744, SecondsToTicks(0.999),
                                          SecondsToTicks(0.999), 20, -20);
  EXPECT_LT(i.round2, i.reply2);
  EXPECT_TRUE(ValidateIntervals(i).ok()) << ValidateIntervals(i);
}

TEST(DsTwrTest, ReplyLongerThanRoundIsRejectedWithReason) {
  DsTwrIntervals i{.round1 = 19000000, .reply1 = 19200000, .round2 = 32066000, .reply2 = 32000000};
  const absl::Status s = ValidateIntervals(i);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("round1"), std::string::npos) << s;
  EXPECT_NE(s.message().find("shorter than reply1"), std::string::npos) << s;
}

TEST(DsTwrTest, ReplyAboveTheConfiguredMaximumIsRejected) {
  IntervalLimits limits;
  limits.max_reply_ticks = static_cast<int64_t>(SecondsToTicks(0.01));
  const DsTwrIntervals i =
      ModelIntervals(MetersToTicks(2), 65744, SecondsToTicks(0.02), SecondsToTicks(300e-6), 0, 0);
  const absl::Status s = ValidateIntervals(i, limits);
  EXPECT_NE(s.message().find("reply1"), std::string::npos) << s;
  EXPECT_NE(s.message().find("accepted reply range"), std::string::npos) << s;
}

TEST(DsTwrTest, OutOfOrderTimestampsAreRejected) {
  // resp_tx before poll_rx: the reply wraps to ~17 s.
  const DsTwrTimestamps t{.poll_tx = 1000,
                          .poll_rx = 70000,
                          .resp_tx = 50000,
                          .resp_rx = 21200,
                          .final_tx = 31200,
                          .final_rx = 80200};
  const absl::Status s = ValidateIntervals(ComputeIntervals(t));
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("reply1"), std::string::npos) << s;
}

TEST(DsTwrTest, RoundFarBeyondMaximumRangeIsRejected) {
  const DsTwrIntervals i = ModelIntervals(MetersToTicks(5000), 65744, SecondsToTicks(300e-6),
                                          SecondsToTicks(500e-6), 0, 0);
  const absl::Status s = ValidateIntervals(i);
  EXPECT_NE(s.message().find("exceeds reply1"), std::string::npos) << s;
}

}  // namespace
}  // namespace uwb
