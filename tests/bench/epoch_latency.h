// Latency of live fixes measured from the ingest side, shared by the feed benchmarks: a fix
// published under its epoch's first time t is made of its tag's samples in [t, t + epoch)
// before the tag's next fix, so the earliest moment the server could have had the whole epoch
// is when the last of those samples was sent. Latency from that send to a client's receipt is
// an upper bound of commit -> client (it includes the gRPC send and the commit), whatever rule
// closed the epoch. Header-only.
#pragma once

#include <algorithm>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "server/core/ranging_sample.h"
#include "tests/bench/bench_util.h"

namespace uwb::bench {

// Fixes that reached a client: tag -> (fix time_ns, arrival).
using Arrivals =
    std::unordered_map<std::string, std::vector<std::pair<int64_t, Clock::time_point>>>;

class EpochSamples {
 public:
  // `samples` as sent, in order; a tag is the device whose id starts with 'T'.
  EpochSamples(const std::vector<RangingSample>& samples, int64_t epoch_ns) : epoch_ns_(epoch_ns) {
    for (size_t i = 0; i < samples.size(); ++i) {
      const RangingSample& r = samples[i];
      const std::string& tag = r.initiator[0] == 'T' ? r.initiator : r.responder;
      by_tag_[tag].emplace_back(r.time_ns.value_or(0), i);
    }
    for (auto& [tag, v] : by_tag_) std::sort(v.begin(), v.end());
  }

  // Per arrived fix, milliseconds from the send of its epoch's last sample (`sent_at(index)`,
  // nullopt when that sample was not sent) to its arrival. `*matched` counts the fixes that had
  // such a sample. A fix several clients received counts once, at its latest arrival. With
  // `first_rounds`, each tag's first fix goes there instead: the tracker does not yet know which
  // anchors a new tag ranges with, so its first round waits for its epoch deadline (100 ms) by
  // design, and with 1000 tags those are 2 % of a 5 s run's fixes — the p99 of a steady stream
  // would be that deadline.
  std::vector<double> LatenciesMs(
      Arrivals arrivals, const std::function<std::optional<Clock::time_point>(size_t)>& sent_at,
      size_t* matched, std::vector<double>* first_rounds = nullptr) const {
    std::vector<double> out;
    *matched = 0;
    for (auto& [tag, fixes] : arrivals) {
      std::sort(fixes.begin(), fixes.end());
      auto it = by_tag_.find(tag);
      if (it == by_tag_.end()) continue;
      const auto& samples = it->second;
      for (size_t k = 0; k < fixes.size(); ++k) {
        const int64_t start = fixes[k].first;
        int64_t end = start + epoch_ns_;
        if (k + 1 < fixes.size()) end = std::min(end, fixes[k + 1].first);
        auto last =
            std::lower_bound(samples.begin(), samples.end(), std::pair<int64_t, size_t>(end, 0));
        if (last == samples.begin()) continue;
        --last;
        if (last->first < start) continue;
        const std::optional<Clock::time_point> sent = sent_at(last->second);
        if (!sent) continue;
        ++*matched;
        const double ms = Seconds(fixes[k].second - *sent) * 1e3;
        (start == fixes.front().first && first_rounds != nullptr ? *first_rounds : out)
            .push_back(ms);
      }
    }
    return out;
  }

 private:
  int64_t epoch_ns_;
  std::unordered_map<std::string, std::vector<std::pair<int64_t, size_t>>>
      by_tag_;  // (time, index)
};

// The q-quantile (0..1) of `v`; 0 when empty.
inline double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

}  // namespace uwb::bench
