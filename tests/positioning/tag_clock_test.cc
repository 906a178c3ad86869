// The tag's clock as the epoch time base: unwrapping across the 40-bit wrap (in order, out of
// order, across long gaps with and without wall times), which stamp is the tag's, its drift,
// restarts, and the Unix mapping of a log replayed without times.
#include "server/core/positioning/tag_clock.h"

#include "gtest/gtest.h"
#include "tests/live/tag_exchanges.h"

namespace uwb::positioning {
namespace {

using live::test::Exchange;
using live::test::TagRadio;

constexpr int64_t kStartNs = 1'700'000'000'000'000'000;
constexpr double kWrapS = static_cast<double>(kTimestampModulus) / kTicksPerSecond;  // 17.2 s

int64_t Ns(double s) { return static_cast<int64_t>(std::llround(s * 1e9)); }

TEST(TagClockTest, TheTagsStampIsPollTxAsInitiatorAndPollRxAsResponder) {
  TagRadio radio;
  const RangingSample initiated = Exchange("T0", "A0", 1.0, 3.0, radio);
  EXPECT_EQ(TagStampOf(initiated, true).ticks, initiated.timestamps.poll_tx);
  radio.initiates = false;
  const RangingSample responded = Exchange("T0", "A0", 1.0, 3.0, radio);
  EXPECT_EQ(TagStampOf(responded, false).ticks, responded.timestamps.poll_rx);
  // The poll reached the tag one flight (and the delays) after it left the anchor.
  EXPECT_NEAR(static_cast<double>(TagStampOf(responded, false).ticks),
              static_cast<double>(live::test::Counter(radio.origin_ticks, 0, 1.0)), 1e5);
}

TEST(TagClockTest, TheDriftIsTheTagsRateAgainstTheAnchorsWhicheverDeviceInitiates) {
  for (bool initiates : {true, false}) {
    SCOPED_TRACE(initiates ? "tag initiates" : "tag responds");
    TagRadio radio;
    radio.ppm = -17;
    radio.initiates = initiates;
    EXPECT_NEAR(TagStampOf(Exchange("T0", "A0", 1.0, 7.0, radio), initiates).rate_ppm, -17, 0.1);
  }
}

TEST(TagClockTest, RoundsEvery100MsAcrossThreeWrapsWithoutWallTimeKeepTheirSpacing) {
  TagRadio radio;
  radio.origin_ticks = kTimestampMask - 1000;  // wraps at once, then every 17.2 s
  TagClock clock;
  int64_t previous_ticks = 0, first_ns = 0;
  for (int round = 0; round < 600; ++round) {  // 60 s
    const double t = round * 0.1;
    // A replay: every sample arrives with the same (server) time.
    const TagClock::Reading r =
        clock.Read(TagStampOf(Exchange("T0", "A0", t, 3.0, radio), true), kStartNs);
    ASSERT_FALSE(r.reset) << "round " << round;
    if (round == 0) {
      first_ns = r.unix_ns;
    } else {
      ASSERT_NEAR(static_cast<double>(r.ticks - previous_ticks), SecondsToTicks(0.1), 2)
          << "round " << round;
    }
    previous_ticks = r.ticks;
    // The mapping follows the (frozen) wall clock at most 100 ppm: the replay keeps its spacing.
    EXPECT_NEAR(static_cast<double>(r.unix_ns - first_ns), t * 1e9, t * 1e9 * 1.01e-4 + 2)
        << "round " << round;
  }
  EXPECT_GT(previous_ticks, static_cast<int64_t>(3 * kTimestampModulus));
}

TEST(TagClockTest, OutOfOrderStampsNearAWrapUnwrapToTheirTrueOrder) {
  TagRadio radio;
  radio.origin_ticks = kTimestampMask - static_cast<uint64_t>(SecondsToTicks(0.05));
  TagClock clock;
  const double times[] = {0.0, 0.1, 0.03, 0.2, 0.15, 0.06};  // wraps at 0.05 s
  std::vector<int64_t> ticks;
  for (double t : times) {
    ticks.push_back(
        clock.Read(TagStampOf(Exchange("T0", "A0", t, 3.0, radio), true), kStartNs + Ns(t)).ticks);
  }
  for (size_t k = 1; k < ticks.size(); ++k) {
    EXPECT_NEAR(static_cast<double>(ticks[k] - ticks[0]), SecondsToTicks(times[k]), 2)
        << "stamp " << k << " at " << times[k] << " s";
  }
}

TEST(TagClockTest, AGapOfSeveralWrapsTakesItsLapsFromTheWallClock) {
  TagRadio radio;
  radio.ppm = 12;
  TagClock clock;
  for (int k = 0; k < 20; ++k) {  // 2 s of rounds: learns the drift
    const double t = k * 0.1;
    clock.Read(TagStampOf(Exchange("T0", "A0", t, 3.0, radio), true), kStartNs + Ns(t));
  }
  EXPECT_NEAR(clock.drift_ppm(), 12, 0.5);
  // Asleep for 3.5 wraps (60 s): the nearest lap alone would be 1.7 wraps short.
  const double later = 1.9 + 3.5 * kWrapS;
  const TagClock::Reading r =
      clock.Read(TagStampOf(Exchange("T0", "A0", later, 3.0, radio), true), kStartNs + Ns(later));
  EXPECT_FALSE(r.reset);
  EXPECT_NEAR(static_cast<double>(r.ticks) - static_cast<double>(radio.origin_ticks),
              later * kTicksPerSecond * (1 + 12e-6), 1000);
  EXPECT_NEAR(static_cast<double>(r.unix_ns - kStartNs), later * 1e9, 1e6)
      << "the fix time is the wall time to within 1 ms";
}

TEST(TagClockTest, AClockThatJumpsBackSecondsStartsAfresh) {
  TagRadio radio;
  TagClock clock;
  clock.Read(TagStampOf(Exchange("T0", "A0", 5.0, 3.0, radio), true), kStartNs);
  const TagClock::Reading late =
      clock.Read(TagStampOf(Exchange("T0", "A0", 4.9, 3.0, radio), true), kStartNs + Ns(0.1));
  EXPECT_FALSE(late.reset) << "100 ms back is a late arrival, not a restart";
  // The tag rebooted: its counter reads 3 s less than before.
  const TagClock::Reading restarted =
      clock.Read(TagStampOf(Exchange("T0", "A0", 2.0, 3.0, radio), true), kStartNs + Ns(0.2));
  EXPECT_TRUE(restarted.reset);
  EXPECT_EQ(restarted.unix_ns, kStartNs + Ns(0.2)) << "mapped from the wall time afresh";
  const TagClock::Reading next =
      clock.Read(TagStampOf(Exchange("T0", "A0", 2.1, 3.0, radio), true), kStartNs + Ns(0.3));
  EXPECT_FALSE(next.reset);
  EXPECT_NEAR(static_cast<double>(next.ticks - restarted.ticks), SecondsToTicks(0.1), 2);
}

TEST(TagClockTest, AMappingFallingBehindTheWallClockByMoreThanASecondJumpsToIt) {
  TagRadio radio;
  TagClock clock;
  clock.Read(TagStampOf(Exchange("T0", "A0", 0.0, 3.0, radio), true), kStartNs);
  // The wall clock says 3 s passed, the tag's 0.1 s (a gateway whose clock stepped, say).
  const TagClock::Reading r =
      clock.Read(TagStampOf(Exchange("T0", "A0", 0.1, 3.0, radio), true), kStartNs + Ns(3.0));
  EXPECT_EQ(r.unix_ns, kStartNs + Ns(3.0));
  // Behind by less: followed at most 100 ppm of the elapsed time.
  const TagClock::Reading s =
      clock.Read(TagStampOf(Exchange("T0", "A0", 0.2, 3.0, radio), true), kStartNs + Ns(3.5));
  EXPECT_NEAR(static_cast<double>(s.unix_ns - r.unix_ns), 0.1e9 * (1 + 1e-4), 2);
}

}  // namespace
}  // namespace uwb::positioning
