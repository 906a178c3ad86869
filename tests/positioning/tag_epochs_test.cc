// A tag's rounds on its own clock: closed as soon as complete, by the next round, by an anchor
// ranging again, and what happens to stragglers and to reordered stamps.
#include "server/core/positioning/tag_epochs.h"

#include "gtest/gtest.h"
#include "server/core/dw1000_time.h"

namespace uwb::positioning {
namespace {

using Why = ClosedEpoch::Why;
const int64_t kWindow = static_cast<int64_t>(SecondsToTicks(0.05));
int64_t Ticks(double s) { return static_cast<int64_t>(SecondsToTicks(s)); }

// Adds anchors `ids` 1 ms apart from t_s; returns the epochs closed meanwhile.
std::vector<ClosedEpoch> Round(TagEpochs& epochs, const std::vector<std::string>& ids, double t_s,
                               int* late = nullptr) {
  std::vector<ClosedEpoch> closed;
  for (size_t k = 0; k < ids.size(); ++k) {
    const double t = t_s + static_cast<double>(k) * 1e-3;
    if (!epochs.Add(ids[k], 1.0, Ticks(t), static_cast<int64_t>(t * 1e9), closed) && late) {
      ++*late;
    }
  }
  return closed;
}

TEST(TagEpochsTest, TheFirstRoundClosesWhenTheNextBeginsLaterOnesWhenComplete) {
  TagEpochs epochs(kWindow);
  EXPECT_TRUE(Round(epochs, {"A0", "A1", "A2", "A3"}, 0.0).empty()) << "nothing to expect yet";
  std::vector<ClosedEpoch> closed = Round(epochs, {"A0", "A1", "A2", "A3"}, 0.1);
  ASSERT_EQ(closed.size(), 2u) << "the first by the next round, the second once complete";
  EXPECT_EQ(closed[0].why, Why::kNextRound);
  EXPECT_EQ(closed[0].unix_ns, 0);
  EXPECT_EQ(closed[0].ranges_m.size(), 4u);
  EXPECT_EQ(closed[1].why, Why::kComplete);
  EXPECT_EQ(closed[1].unix_ns, 100'000'000);
  EXPECT_FALSE(epochs.open());
}

TEST(TagEpochsTest, AStragglerOfASolvedRoundIsLateAndExpectedNextRound) {
  TagEpochs epochs(kWindow);
  Round(epochs, {"A0", "A1", "A2"}, 0.0);
  ASSERT_EQ(Round(epochs, {"A0", "A1", "A2"}, 0.1).size(), 2u);
  int late = 0;
  EXPECT_TRUE(Round(epochs, {"A3"}, 0.104, &late).empty());
  EXPECT_EQ(late, 1) << "its round was solved without it";
  EXPECT_EQ(epochs.expected(), (std::vector<std::string>{"A0", "A1", "A2", "A3"}));
  // Next round: three anchors no longer complete it; the fourth does.
  EXPECT_TRUE(Round(epochs, {"A0", "A1", "A2"}, 0.2).empty());
  std::vector<ClosedEpoch> closed = Round(epochs, {"A3"}, 0.203);
  ASSERT_EQ(closed.size(), 1u);
  EXPECT_EQ(closed[0].why, Why::kComplete);
  EXPECT_EQ(closed[0].ranges_m.size(), 4u);
}

TEST(TagEpochsTest, StampsReorderedWithinARoundJoinIt) {
  TagEpochs epochs(kWindow);
  std::vector<ClosedEpoch> closed;
  for (double t : {0.003, 0.001, 0.004, 0.0}) {
    EXPECT_TRUE(epochs.Add("A" + std::to_string(static_cast<int>(t * 1000)), 1.0, Ticks(t),
                           static_cast<int64_t>(t * 1e9), closed));
  }
  epochs.Close(Why::kDeadline, closed);
  ASSERT_EQ(closed.size(), 1u);
  EXPECT_EQ(closed[0].ranges_m.size(), 4u);
  EXPECT_EQ(closed[0].unix_ns, 0) << "the round's earliest stamp";
  EXPECT_EQ(closed[0].why, Why::kDeadline);
}

TEST(TagEpochsTest, AnAnchorRangingAgainStartsTheNextRoundOfAFastTag) {
  TagEpochs epochs(kWindow);  // 50 ms window, rounds every 20 ms
  std::vector<ClosedEpoch> closed = Round(epochs, {"A0", "A1", "A2"}, 0.0);
  closed = Round(epochs, {"A0", "A1", "A2"}, 0.02);
  ASSERT_EQ(closed.size(), 2u);
  EXPECT_EQ(closed[0].why, Why::kRepeatedAnchor);
  EXPECT_EQ(closed[1].why, Why::kComplete);
  int late = 0;
  closed = Round(epochs, {"A0", "A1", "A2"}, 0.04, &late);
  EXPECT_EQ(late, 0) << "inside the last round's window, but its anchors ranged again";
  ASSERT_EQ(closed.size(), 1u);
  EXPECT_EQ(closed[0].unix_ns, 40'000'000);
}

TEST(TagEpochsTest, AStampBeforeTheOpenRoundByMoreThanAWindowIsLate) {
  TagEpochs epochs(kWindow);
  std::vector<ClosedEpoch> closed;
  EXPECT_TRUE(epochs.Add("A0", 1.0, Ticks(0.2), 200'000'000, closed));
  EXPECT_TRUE(epochs.Add("A1", 1.0, Ticks(0.201), 201'000'000, closed));
  EXPECT_FALSE(epochs.Add("A2", 1.0, Ticks(0.1), 100'000'000, closed));
  EXPECT_TRUE(closed.empty());
}

}  // namespace
}  // namespace uwb::positioning
