// The tag epochs of a simulated site, as the evaluation programs solve them: each tag's
// exchanges with anchors grouped into 50 ms epochs, ranged with the true delays (a perfect
// calibration), each handed over with the mean time of its exchanges.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "client/sim/scenario.h"
#include "server/core/ds_twr.h"
#include "server/core/positioning/trilateration.h"

namespace uwb::positioning {

// Calls `solve(tag, ranges, mean_ns)` for every epoch, in time order per tag.
template <typename Solve>
void ForEachEpoch(const sim::Simulation& sim, Solve solve) {
  struct Open {
    std::vector<AnchorRange> ranges;
    int64_t start_ns = 0, sum_ns = 0;  // offsets from the start: Unix ns sums overflow
  };
  std::map<std::string, Open> open;
  auto close = [&](const std::string& tag, Open& e) {
    if (e.ranges.empty()) return;
    solve(tag, e.ranges, e.start_ns + e.sum_ns / static_cast<int64_t>(e.ranges.size()));
    e.ranges.clear();
  };
  const sim::Truth& truth = sim.truth;
  for (const RangingSample& s : sim.samples) {
    const sim::TruthDevice* tag = truth.Find(s.initiator);
    const sim::TruthDevice* anchor = truth.Find(s.responder);
    if (tag->is_anchor || !anchor->is_anchor) continue;
    Open& e = open[tag->id];
    if (!e.ranges.empty() && *s.time_ns - e.start_ns >= 50'000'000) close(tag->id, e);
    if (e.ranges.empty()) e.start_ns = *s.time_ns, e.sum_ns = 0;
    const double tof = DelayCorrectedAdsTofTicks(ComputeIntervals(s.timestamps),
                                                 tag->delay_ticks + anchor->delay_ticks);
    e.ranges.push_back(
        {anchor->id, *anchor->position_m, TicksToMeters(tof, truth.speed_of_light_mps)});
    e.sum_ns += *s.time_ns - e.start_ns;
  }
  for (auto& [tag, e] : open) close(tag, e);
}

}  // namespace uwb::positioning
