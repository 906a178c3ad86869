// A simulated site whose every tag ranges at 10 Hz from the first epoch on, for the feed
// benchmarks. The simulator runs a round's exchanges one after another (1000 tags take
// seconds of simulated time), so each tag's times are shifted to start within the first
// 100 ms, and the samples re-sorted by time. The chip timestamps are untouched. Header-only.
#pragma once

#include <algorithm>
#include <cstdint>
#include <map>
#include <string>

#include "client/sim/scenario.h"

namespace uwb::bench {

inline sim::Simulation TenHzSite(const sim::SiteParams& site, uint64_t seed) {
  sim::Simulation s = sim::SimulateSite(site, {}, {}, seed);
  auto tag_of = [](const RangingSample& r) -> const std::string& {
    return r.initiator[0] == 'T' ? r.initiator : r.responder;
  };
  std::map<std::string, int64_t> first;
  for (const RangingSample& r : s.samples) first.try_emplace(tag_of(r), *r.time_ns);
  const int64_t t0 = s.samples.front().time_ns.value_or(0);
  int k = 0;
  std::map<std::string, int64_t> shift;
  for (const auto& [tag, t] : first) shift[tag] = t - t0 - (k++ % 100) * 1'000'000;
  for (RangingSample& r : s.samples) *r.time_ns -= shift[tag_of(r)];
  std::stable_sort(
      s.samples.begin(), s.samples.end(),
      [](const RangingSample& a, const RangingSample& b) { return *a.time_ns < *b.time_ns; });
  return s;
}

}  // namespace uwb::bench
