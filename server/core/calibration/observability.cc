#include "server/core/calibration/observability.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace uwb::calibration {
namespace {

// At most this many ids are spelled out in one list.
constexpr size_t kMaxListed = 12;

std::string Ids(const std::vector<std::string>& names, const std::vector<int>& members) {
  std::vector<std::string> out;
  for (size_t k = 0; k < members.size() && k < kMaxListed; ++k) out.push_back(names[members[k]]);
  std::string s = absl::StrJoin(out, ",");
  if (members.size() > kMaxListed) absl::StrAppend(&s, ",... (", members.size(), " devices)");
  return s;
}

std::string Set(const std::vector<std::string>& names, const std::vector<int>& members) {
  return members.size() == 1 ? names[members[0]] : absl::StrCat("{", Ids(names, members), "}");
}

}  // namespace

std::vector<GraphComponent> PairGraphComponents(int devices,
                                                const std::vector<std::pair<int, int>>& edges) {
  std::vector<std::vector<int>> adjacent(devices);
  for (const auto& [a, b] : edges) {
    adjacent[a].push_back(b);
    adjacent[b].push_back(a);
  }
  std::vector<int> colour(devices, -1);
  std::vector<GraphComponent> out;
  for (int start = 0; start < devices; ++start) {
    if (colour[start] >= 0) continue;
    GraphComponent c;
    c.bipartite = true;
    std::vector<int> stack = {start};
    colour[start] = 0;
    while (!stack.empty()) {
      const int u = stack.back();
      stack.pop_back();
      c.devices.push_back(u);
      (colour[u] == 0 ? c.side_a : c.side_b).push_back(u);
      for (int w : adjacent[u]) {
        if (colour[w] < 0) {
          colour[w] = 1 - colour[u];
          stack.push_back(w);
        } else if (colour[w] == colour[u]) {
          c.bipartite = false;
        }
      }
    }
    std::sort(c.devices.begin(), c.devices.end());
    std::sort(c.side_a.begin(), c.side_a.end());
    std::sort(c.side_b.begin(), c.side_b.end());
    if (!c.bipartite) c.side_a.clear(), c.side_b.clear();
    out.push_back(std::move(c));
  }
  return out;
}

absl::Status CheckObservability(const std::vector<std::string>& device_ids,
                                const std::vector<std::pair<int, int>>& edges,
                                bool require_connected, const std::string& hint) {
  const std::vector<GraphComponent> components =
      PairGraphComponents(static_cast<int>(device_ids.size()), edges);
  // The main component: the largest resolvable one, else the largest.
  int main = -1;
  for (int k = 0; k < static_cast<int>(components.size()); ++k) {
    const GraphComponent& c = components[k];
    if (main < 0) {
      main = k;
      continue;
    }
    const GraphComponent& m = components[main];
    if (std::make_pair(!c.bipartite, c.devices.size()) >
        std::make_pair(!m.bipartite, m.devices.size())) {
      main = k;
    }
  }
  std::vector<std::string> problems;
  const GraphComponent& m = components[main];
  for (int k = 0; k < static_cast<int>(components.size()); ++k) {
    const GraphComponent& c = components[k];
    const bool isolated = c.devices.size() == 1;
    if (k != main && (require_connected || isolated)) {
      problems.push_back(absl::StrCat(
          Set(device_ids, c.devices), isolated ? " has no usable pair" : " is not connected to ",
          isolated ? "" : Set(device_ids, m.devices), ": range ", isolated ? "it" : "any of ",
          isolated ? "" : Ids(device_ids, c.devices), " with any of ", Ids(device_ids, m.devices)));
      continue;
    }
    if (!c.bipartite) continue;
    if (isolated) {
      problems.push_back(absl::StrCat(device_ids[c.devices[0]],
                                      " has no usable pair: range it with two devices that "
                                      "range with each other"));
    } else if (c.side_a.size() == 1 && c.side_b.size() == 1) {
      problems.push_back(absl::StrCat(
          Set(device_ids, c.devices), " cannot be resolved: one pair gives only the sum of their ",
          "delays; range a third device with both to close an odd cycle"));
    } else {
      const bool both = c.side_a.size() > 1 && c.side_b.size() > 1;
      problems.push_back(absl::StrCat(
          Set(device_ids, c.devices), " cannot be resolved: its pairs only join ",
          Set(device_ids, c.side_a), " with ", Set(device_ids, c.side_b),
          " (a bipartite graph), so +d on one side and -d on the other fits equally; add a pair "
          "inside ",
          Set(device_ids, c.side_a.size() > 1 ? c.side_a : c.side_b),
          both ? absl::StrCat(" or inside ", Set(device_ids, c.side_b)) : std::string(),
          " to close an odd cycle"));
    }
  }
  if (problems.empty()) return absl::OkStatus();
  std::string message = absl::StrCat("antenna delays are not determined by the measured pairs: ",
                                     absl::StrJoin(problems, "; "));
  if (!hint.empty()) absl::StrAppend(&message, " (", hint, ")");
  return absl::FailedPreconditionError(message);
}

}  // namespace uwb::calibration
