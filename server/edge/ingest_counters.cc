#include "server/edge/ingest_counters.h"

namespace uwb::edge {

void IngestCounters::Add(const std::string& gateway, int64_t accepted, int64_t duplicates,
                         int64_t rejected) {
  std::lock_guard lock(mu_);
  auto it = by_gateway_.find(gateway);
  if (it == by_gateway_.end()) {
    const bool room = by_gateway_.size() < max_gateways_;
    it = by_gateway_.try_emplace(room ? gateway : std::string(kOtherGateways)).first;
  }
  it->second.samples_accepted += accepted;
  it->second.samples_duplicate += duplicates;
  it->second.samples_rejected += rejected;
  ++it->second.batches;
}

std::map<std::string, GatewayIngestTotals> IngestCounters::Snapshot() const {
  std::lock_guard lock(mu_);
  return by_gateway_;
}

}  // namespace uwb::edge
