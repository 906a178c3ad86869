// Whether pair sums T_dA + T_dB determine every individual delay: they do exactly when each
// connected component of the measured pair graph has an odd cycle (is not bipartite). This
// checks the graph and explains, by device, what is unresolved and which measurement fixes it.
// Pure functions; thread-safe.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"

namespace uwb::calibration {

struct GraphComponent {
  std::vector<int> devices;  // sorted
  bool bipartite = false;
  std::vector<int> side_a, side_b;  // the two colour classes when bipartite
};

// Connected components of the undirected graph on `devices` nodes (edges may repeat).
std::vector<GraphComponent> PairGraphComponents(int devices,
                                                const std::vector<std::pair<int, int>>& edges);

// OK when every component is non-bipartite (and, if `require_connected`, there is one).
// Otherwise FAILED_PRECONDITION naming the unresolved devices and the fix, e.g.
//   "A3 is not connected to {A0,A1,A2}: range A3 with any of A0,A1,A2" or
//   "{A0,A1,T0,T1} cannot be resolved: its pairs only join {A0,A1} with {T0,T1} (bipartite), so
//    +d on one side and -d on the other fits equally; add a pair inside {A0,A1} or inside
//    {T0,T1} to close an odd cycle".
// `hint` (e.g. the pairs excluded for too few samples) is appended when not empty.
absl::Status CheckObservability(const std::vector<std::string>& device_ids,
                                const std::vector<std::pair<int, int>>& edges,
                                bool require_connected, const std::string& hint = "");

}  // namespace uwb::calibration
