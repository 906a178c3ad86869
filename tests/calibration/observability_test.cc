// Observability: which pair graphs determine individual delays, and the explanations.
#include "server/core/calibration/observability.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace uwb::calibration {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

TEST(ObservabilityTest, TriangleIsResolvable) {
  EXPECT_TRUE(CheckObservability({"A0", "A1", "A2"}, {{0, 1}, {1, 2}, {0, 2}}, true).ok());
}

TEST(ObservabilityTest, AnchorTagOnlyGraphIsBipartite) {
  // Two anchors and two tags, every anchor with every tag: a 4-cycle, no odd cycle.
  const absl::Status s =
      CheckObservability({"A0", "A1", "T0", "T1"}, {{0, 2}, {0, 3}, {1, 2}, {1, 3}}, true);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(s.message()), HasSubstr("only join {A0,A1} with {T0,T1}"));
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("add a pair inside {A0,A1} or inside {T0,T1} to close an odd cycle"));
}

TEST(ObservabilityTest, DisconnectedGraphNamesTheDetachedDevicesAndTheFix) {
  const std::vector<std::string> ids = {"A0", "A1", "A2", "B0", "B1", "B2", "A3"};
  const std::vector<std::pair<int, int>> edges = {{0, 1}, {1, 2}, {0, 2}, {3, 4}, {4, 5}, {3, 5}};
  const absl::Status s = CheckObservability(ids, edges, true, "excluded: A3->A0 has only 4");
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  const std::string m(s.message());
  EXPECT_THAT(m, HasSubstr("{B0,B1,B2} is not connected to {A0,A1,A2}: range any of B0,B1,B2 "
                           "with any of A0,A1,A2"));
  EXPECT_THAT(m, HasSubstr("A3 has no usable pair: range it with any of A0,A1,A2"));
  EXPECT_THAT(m, HasSubstr("(excluded: A3->A0 has only 4)"));
  // Two separately resolvable triangles are fine once connection is not required; A3 is not.
  const absl::Status relaxed = CheckObservability(ids, edges, false);
  EXPECT_EQ(relaxed.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(relaxed.message()), Not(HasSubstr("B0")));
  EXPECT_TRUE(CheckObservability({"A0", "A1", "A2", "B0", "B1", "B2"}, edges, false).ok());
}

TEST(ObservabilityTest, OnePairNeedsAThirdDevice) {
  const absl::Status s = CheckObservability({"A0", "A1"}, {{0, 1}, {1, 0}}, true);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(s.message()), HasSubstr("range a third device with both"));
}

TEST(ObservabilityTest, ComponentsAndSides) {
  const std::vector<GraphComponent> c = PairGraphComponents(5, {{0, 1}, {1, 2}, {3, 4}});
  ASSERT_EQ(c.size(), 2u);
  EXPECT_TRUE(c[0].bipartite);
  EXPECT_EQ(c[0].side_a, (std::vector<int>{0, 2}));
  EXPECT_EQ(c[0].side_b, (std::vector<int>{1}));
  EXPECT_EQ(c[1].devices, (std::vector<int>{3, 4}));
}

}  // namespace
}  // namespace uwb::calibration
