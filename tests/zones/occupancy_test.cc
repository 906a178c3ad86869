// The per-(tag, zone) state machine: enter/exit after the minimum dwell, hysteresis around the
// boundary, flagged fixes ignored, zone changes and restored occupancy. Fix times are explicit,
// so every expectation is exact.
#include "server/core/zones/occupancy.h"

#include <random>

#include "gtest/gtest.h"

namespace uwb::zones {
namespace {

constexpr int64_t kSecond = 1'000'000'000;
constexpr int64_t kStep = kSecond / 10;  // fixes at 10 Hz

Zone SquareAt(const std::string& id, double x0, double y0, double size) {
  return Zone{id, {{x0, y0}, {x0 + size, y0}, {x0 + size, y0 + size}, {x0, y0 + size}}, {}, {}};
}

Fix At(int64_t time_ns, double x, double y, bool good = true, const std::string& tag = "T0") {
  return Fix{tag, time_ns, x, y, 0, good};
}

HysteresisOptions Options(double margin_m, int64_t dwell_ns) {
  HysteresisOptions o;
  o.margin_m = margin_m;
  o.min_dwell_ns = dwell_ns;
  return o;
}

// Feeds the fixes in order and returns every event.
std::vector<ZoneEvent> Feed(Occupancy& occupancy, const std::vector<Fix>& fixes) {
  std::vector<ZoneEvent> all;
  for (const Fix& f : fixes) {
    for (ZoneEvent& e : occupancy.Observe(f)) all.push_back(std::move(e));
  }
  return all;
}

// A straight walk from (x0, y) to (x1, y) at 1 m/s, one fix per kStep, from time 0.
std::vector<Fix> Walk(double x0, double x1, double y) {
  std::vector<Fix> fixes;
  const int steps = static_cast<int>(std::abs(x1 - x0) * 10 + 0.5);
  for (int k = 0; k <= steps; ++k) {
    fixes.push_back(At(k * kStep, x0 + (x1 - x0) * k / steps, y));
  }
  return fixes;
}

TEST(OccupancyTest, WalkThroughGivesOneEnterAndOneExitAtTheMarginsAfterTheDwell) {
  Occupancy occupancy(Options(0.25, kSecond));
  occupancy.SetZones({SquareAt("dock", 4, 0, 2)});  // x 4..6, y 0..2
  const std::vector<ZoneEvent> events = Feed(occupancy, Walk(0, 10, 1));
  ASSERT_EQ(events.size(), 2u);
  // Inside by >= 0.25 m from x = 4.3 (t = 4.3 s), confirmed 1 s later at x = 5.3 (still inside
  // by 0.7). Outside by more than 0.25 m from x = 6.3, confirmed at x = 7.3.
  EXPECT_EQ(events[0].kind, EventKind::kEnter);
  EXPECT_EQ(events[0].zone, "dock");
  EXPECT_EQ(events[0].tag, "T0");
  EXPECT_EQ(events[0].time_ns, 43 * kStep);
  EXPECT_EQ(events[0].confirmed_ns, 53 * kStep);
  EXPECT_NEAR(events[0].x_m, 4.3, 1e-9);
  EXPECT_NEAR(events[0].y_m, 1, 1e-9);
  EXPECT_EQ(events[1].kind, EventKind::kExit);
  EXPECT_EQ(events[1].time_ns, 63 * kStep);
  EXPECT_EQ(events[1].confirmed_ns, 73 * kStep);
  EXPECT_TRUE(occupancy.Inside().empty());
  EXPECT_EQ(occupancy.states(), 0u) << "a tag out of every zone holds no state";
}

// The acceptance case: a tag walks along a zone's edge for a minute with 5 cm fix noise (the
// site's typical p95). With the default margin and dwell there is not one event; the same
// walk without hysteresis flickers, so the test shows what the margin buys.
TEST(OccupancyTest, TagWalkingAlongTheBoundaryWithNoiseDoesNotFlicker) {
  std::vector<Fix> fixes;
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 0.05);
  for (int k = 0; k < 600; ++k) {
    fixes.push_back(At(k * kStep, 1 + 0.013 * k + noise(rng), 10 + noise(rng)));  // edge y = 10
  }
  Occupancy damped(HysteresisOptions{});
  damped.SetZones({SquareAt("hall", 0, 0, 10)});
  EXPECT_EQ(Feed(damped, fixes).size(), 0u);

  Occupancy raw(Options(0, 0));
  raw.SetZones({SquareAt("hall", 0, 0, 10)});
  const size_t flickers = Feed(raw, fixes).size();
  std::printf("boundary walk, 600 fixes: %zu events without hysteresis, 0 with\n", flickers);
  EXPECT_GT(flickers, 100u);

  // The same walk 0.6 m inside the edge (the margin + 6 sigma): one enter, never an exit.
  for (Fix& f : fixes) f.y_m -= 0.6;
  Occupancy inside(HysteresisOptions{});
  inside.SetZones({SquareAt("hall", 0, 0, 10)});
  const std::vector<ZoneEvent> events = Feed(inside, fixes);
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, EventKind::kEnter);
  EXPECT_EQ(events[0].time_ns, 0);
  EXPECT_EQ(events[0].confirmed_ns, kSecond);
}

TEST(OccupancyTest, AnExcursionShorterThanTheDwellFiresNothingAndABandFixRestartsTheTiming) {
  Occupancy occupancy(Options(0.3, 2 * kSecond));
  occupancy.SetZones({SquareAt("z", 0, 0, 10)});
  std::vector<Fix> fixes;
  int64_t t = 0;
  for (int k = 0; k < 15; ++k) fixes.push_back(At(t += kStep, 5, 5));  // 1.4 s inside
  fixes.push_back(At(t += kStep, 5, 10.1));                            // in the band
  for (int k = 0; k < 15; ++k) fixes.push_back(At(t += kStep, 5, 5));  // 1.4 s again
  fixes.push_back(At(t += kStep, 5, 12));                              // well outside
  EXPECT_EQ(Feed(occupancy, fixes).size(), 0u) << "two runs of 1.4 s never add up to 2 s";
  EXPECT_EQ(occupancy.states(), 0u);
  // A run of exactly the dwell fires, at its end.
  fixes.clear();
  const int64_t start = t + kStep;
  for (int k = 0; k <= 20; ++k) fixes.push_back(At(start + k * kStep, 5, 5));
  const std::vector<ZoneEvent> events = Feed(occupancy, fixes);
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].time_ns, start);
  EXPECT_EQ(events[0].confirmed_ns, start + 2 * kSecond);
}

TEST(OccupancyTest, FlaggedFixesNeitherStartConfirmNorCancel) {
  Occupancy occupancy(Options(0.3, kSecond));
  occupancy.SetZones({SquareAt("z", 0, 0, 10)});
  std::vector<Fix> suspect;
  for (int k = 0; k < 30; ++k) suspect.push_back(At(k * kStep, 5, 5, /*good=*/false));
  EXPECT_EQ(Feed(occupancy, suspect).size(), 0u) << "3 s of suspect fixes inside";
  EXPECT_EQ(occupancy.states(), 0u);
  // Good inside at 10 s, a suspect fix far outside at 10.5 s, good inside at 11 s: entered.
  const std::vector<ZoneEvent> events =
      Feed(occupancy, {At(10 * kSecond, 5, 5), At(10 * kSecond + kSecond / 2, 50, 50, false),
                       At(11 * kSecond, 5, 5)});
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, EventKind::kEnter);
  EXPECT_EQ(events[0].time_ns, 10 * kSecond);
}

TEST(OccupancyTest, AdjacentZonesGiveTheExitBeforeTheEnterOfOneFix) {
  Occupancy occupancy(Options(0.3, 0));  // dwell 0: fires on the first fix beyond the margin
  occupancy.SetZones({SquareAt("b", 10, 0, 10), SquareAt("a", 0, 0, 10)});
  EXPECT_EQ(occupancy.zones(), 2u);
  ASSERT_EQ(Feed(occupancy, {At(0, 5, 5)}).size(), 1u);
  const std::vector<ZoneEvent> events = Feed(occupancy, {At(kStep, 15, 5)});
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].kind, EventKind::kExit);
  EXPECT_EQ(events[0].zone, "a");
  EXPECT_EQ(events[1].kind, EventKind::kEnter);
  EXPECT_EQ(events[1].zone, "b");
  EXPECT_EQ(occupancy.Inside(), (std::vector<std::pair<std::string, std::string>>{{"b", "T0"}}));
}

TEST(OccupancyTest, HeightBandCountsOnlyTagsWithinIt) {
  Occupancy occupancy(Options(0.3, 0));
  Zone mezzanine = SquareAt("mezz", 0, 0, 10);
  mezzanine.z_min_m = 3;
  mezzanine.z_max_m = 6;
  occupancy.SetZones({mezzanine});
  Fix below = At(0, 5, 5);
  below.z_m = 1;  // under the mezzanine
  EXPECT_EQ(Feed(occupancy, {below}).size(), 0u);
  Fix on = At(kStep, 5, 5);
  on.z_m = 4;
  ASSERT_EQ(Feed(occupancy, {on}).size(), 1u);
  Fix edge = At(2 * kStep, 5, 5);
  edge.z_m = 6.2;  // above the band by less than the margin: still IN
  EXPECT_EQ(Feed(occupancy, {edge}).size(), 0u);
  edge.z_m = 6.4;
  edge.time_ns = 3 * kStep;
  const std::vector<ZoneEvent> exit = Feed(occupancy, {edge});
  ASSERT_EQ(exit.size(), 1u);
  EXPECT_EQ(exit[0].kind, EventKind::kExit);
}

TEST(OccupancyTest, ZoneChangesKeepUnchangedZonesAndDropRemovedOrRedefinedOnes) {
  Occupancy occupancy(Options(0.3, 0));
  occupancy.SetZones({SquareAt("a", 0, 0, 10), SquareAt("b", 20, 0, 10)});
  Feed(occupancy, {At(0, 5, 5, true, "T0"), At(0, 25, 5, true, "T1")});
  ASSERT_EQ(occupancy.Inside().size(), 2u);
  // "a" unchanged, "b" redefined, "c" new: only T0 in "a" remains, silently.
  occupancy.SetZones({SquareAt("a", 0, 0, 10), SquareAt("b", 20, 0, 5), SquareAt("c", 40, 0, 10)});
  EXPECT_EQ(occupancy.Inside(), (std::vector<std::pair<std::string, std::string>>{{"a", "T0"}}));
  occupancy.SetZones({});
  EXPECT_TRUE(occupancy.Inside().empty());
  EXPECT_EQ(occupancy.states(), 0u);
}

TEST(OccupancyTest, RestoredOccupancyExitsWithoutASecondEnter) {
  Occupancy occupancy(Options(0.3, kSecond));
  occupancy.SetZones({SquareAt("a", 0, 0, 10)});
  occupancy.RestoreInside("a", "T0");
  occupancy.RestoreInside("gone", "T0");  // a zone deleted meanwhile: ignored
  EXPECT_EQ(occupancy.Inside(), (std::vector<std::pair<std::string, std::string>>{{"a", "T0"}}));
  EXPECT_EQ(Feed(occupancy, {At(0, 5, 5), At(2 * kSecond, 5, 5)}).size(), 0u) << "already IN";
  const std::vector<ZoneEvent> events =
      Feed(occupancy, {At(3 * kSecond, 20, 5), At(4 * kSecond, 20, 5)});
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, EventKind::kExit);
}

TEST(OccupancyTest, TagsAreIndependent) {
  Occupancy occupancy(Options(0.3, 0));
  occupancy.SetZones({SquareAt("a", 0, 0, 10)});
  const std::vector<ZoneEvent> events = Feed(
      occupancy, {At(0, 5, 5, true, "T0"), At(0, 50, 5, true, "T1"), At(kStep, 5, 5, true, "T1")});
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].tag, "T0");
  EXPECT_EQ(events[1].tag, "T1");
}

TEST(OccupancyTest, HysteresisOptionsAreValidated) {
  EXPECT_TRUE(ValidateHysteresis(HysteresisOptions{}).ok());
  absl::Status s = ValidateHysteresis(Options(-0.1, 0));
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "zone hysteresis margin_m = -0.1 is not accepted; expected >= 0 metres");
  s = ValidateHysteresis(Options(0.3, -1));
  EXPECT_EQ(s.message(), "zone min_dwell_ns = -1 is not accepted; expected >= 0");
}

}  // namespace
}  // namespace uwb::zones
