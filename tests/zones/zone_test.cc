// Zone validation (every refusal names the field and what is accepted) and the geometry the
// occupancy state machine uses: containment and the signed distance to the boundary.
#include "server/core/zones/zone.h"

#include <algorithm>
#include <cmath>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace uwb::zones {
namespace {

using ::testing::HasSubstr;

Zone Square(double size = 10) {
  return Zone{"dock", {{0, 0}, {size, 0}, {size, size}, {0, size}}, std::nullopt, std::nullopt};
}

// An L: the 10 x 10 square without its upper-right 5 x 5 quarter (concave at (5, 5)).
Zone L() { return Zone{"L", {{0, 0}, {10, 0}, {10, 5}, {5, 5}, {5, 10}, {0, 10}}, {}, {}}; }

void ExpectRefused(const Zone& zone, const std::string& part) {
  const absl::Status s = ValidateZone(zone);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_THAT(s.message(), HasSubstr(part));
}

TEST(ZoneTest, AcceptsSimplePolygonsOfEitherOrientation) {
  EXPECT_TRUE(ValidateZone(Square()).ok()) << ValidateZone(Square());
  EXPECT_TRUE(ValidateZone(L()).ok()) << ValidateZone(L());
  Zone clockwise = L();
  std::reverse(clockwise.polygon.begin(), clockwise.polygon.end());
  EXPECT_TRUE(ValidateZone(clockwise).ok()) << ValidateZone(clockwise);
  Zone band = Square();
  band.z_min_m = 0;
  band.z_max_m = 2.5;
  EXPECT_TRUE(ValidateZone(band).ok()) << ValidateZone(band);
}

TEST(ZoneTest, RefusesBadIdsCountsAndCoordinates) {
  Zone z = Square();
  z.id = "loading dock";
  ExpectRefused(z, "zone.id: 'loading dock' contains ' '");
  z.id = "";
  ExpectRefused(z, "zone.id: '' has 0 bytes; 1 to 64 characters");
  z = Square();
  z.polygon.resize(2);
  ExpectRefused(z, "polygon has 2 vertices; 3 to 1000 are accepted");
  z.polygon.clear();
  for (size_t k = 0; k <= kMaxVertices; ++k) {
    const double a = 2 * M_PI * static_cast<double>(k) / (kMaxVertices + 1);
    z.polygon.push_back({std::cos(a), std::sin(a)});
  }
  ExpectRefused(z, "polygon has 1001 vertices");
  z = Square();
  z.polygon[2].y_m = NAN;
  ExpectRefused(z, "polygon[2].y_m = nan is not accepted; expected finite metres");
  z.polygon[2].y_m = 2e6;
  ExpectRefused(z, "polygon[2].y_m = 2e+06 is not accepted");
}

TEST(ZoneTest, RefusesRepeatedVerticesAndAnExplicitClosingVertex) {
  Zone z = Square();
  z.polygon.insert(z.polygon.begin() + 2, z.polygon[1]);
  ExpectRefused(z, "polygon[2] repeats polygon[1] (10,0); consecutive vertices must differ");
  z = Square();
  z.polygon.push_back(z.polygon.front());
  ExpectRefused(z, "the last vertex repeats the first (0,0); the polygon is closed implicitly");
}

TEST(ZoneTest, RefusesSelfIntersectingTouchingAndFoldedPolygons) {
  // A bow tie: edges 0 and 2 cross at (5, 5).
  ExpectRefused(Zone{"bow", {{0, 0}, {10, 10}, {10, 0}, {0, 10}}, {}, {}},
                "polygon edge 0 (vertex 0 -> 1) and edge 2 (vertex 2 -> 3) cross or overlap; "
                "the polygon must be simple");
  // Vertex 4 lies on edge 0 (touching, not crossing).
  ExpectRefused(Zone{"touch", {{0, 0}, {10, 0}, {10, 10}, {5, 10}, {5, 0}, {0, 5}}, {}, {}},
                "cross or overlap");
  // Folds back along one line: (10, 0) -> (5, 0) retraces the edge before it.
  ExpectRefused(Zone{"fold", {{0, 0}, {10, 0}, {5, 0}, {5, 5}}, {}, {}}, "cross or overlap");
  // All on one line.
  ExpectRefused(Zone{"line", {{0, 0}, {1, 1}, {2, 2}}, {}, {}}, "cross or overlap");
}

TEST(ZoneTest, RefusesHalfOrInvertedHeightBands) {
  Zone z = Square();
  z.z_min_m = 1;
  ExpectRefused(z, "only z_min_m is set; give both z_min_m and z_max_m");
  z.z_min_m.reset();
  z.z_max_m = 1;
  ExpectRefused(z, "only z_max_m is set");
  z.z_min_m = 2;
  ExpectRefused(z, "z_min_m = 2, z_max_m = 1 is not accepted; expected z_min_m < z_max_m");
  z.z_min_m = 1;
  ExpectRefused(z, "z_min_m = 1, z_max_m = 1");
  z.z_max_m = INFINITY;
  ExpectRefused(z, "z_max_m = inf is not accepted");
}

TEST(ZoneTest, SignedDistanceIsPositiveInsideNegativeOutsideZeroOnTheBoundary) {
  const Zone sq = Square();
  EXPECT_DOUBLE_EQ(SignedDistanceM(sq, 5, 5, 0), 5);
  EXPECT_DOUBLE_EQ(SignedDistanceM(sq, 1, 5, 0), 1);
  EXPECT_DOUBLE_EQ(SignedDistanceM(sq, -2, 5, 0), -2);
  EXPECT_DOUBLE_EQ(SignedDistanceM(sq, 13, 14, 0), -5);  // to the corner (10, 10)
  EXPECT_DOUBLE_EQ(SignedDistanceM(sq, 10, 3, 0), 0);
  EXPECT_TRUE(Contains(sq, 10, 3, 0)) << "the boundary belongs to the zone";
  EXPECT_TRUE(Contains(sq, 0, 0, 0));
  EXPECT_FALSE(Contains(sq, 10.001, 3, 0));
  // The L's missing quarter is outside, 1 m from its edges at (6, 6); (4, 4) is sqrt(2) from the
  // inner corner (5, 5).
  const Zone l = L();
  EXPECT_TRUE(Contains(l, 2, 8, 0));
  EXPECT_TRUE(Contains(l, 8, 2, 0));
  EXPECT_FALSE(Contains(l, 8, 8, 0));
  EXPECT_NEAR(SignedDistanceM(l, 6, 6, 0), -1, 1e-12);
  EXPECT_NEAR(SignedDistanceM(l, 4, 4, 0), std::sqrt(2.0), 1e-12);
}

TEST(ZoneTest, HeightBandLimitsTheZoneAndEntersTheDistance) {
  Zone z = Square();
  z.z_min_m = 0;
  z.z_max_m = 2;
  EXPECT_DOUBLE_EQ(SignedDistanceM(z, 5, 5, 1.5), 0.5);  // nearer the ceiling than any wall
  EXPECT_DOUBLE_EQ(SignedDistanceM(z, 5, 5, 3), -1);
  EXPECT_DOUBLE_EQ(SignedDistanceM(z, 5, 5, -0.25), -0.25);
  EXPECT_DOUBLE_EQ(SignedDistanceM(z, -3, 5, 1), -3);
  EXPECT_FALSE(Contains(z, 5, 5, 2.01));
  EXPECT_TRUE(Contains(z, 5, 5, 2));
}

}  // namespace
}  // namespace uwb::zones
