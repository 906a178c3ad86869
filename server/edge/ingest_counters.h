// Ingest totals by gateway since start, for /metrics: samples accepted (new rows), duplicates,
// rejected by the ingest policy, and batches acknowledged. Gateway ids come from the wire, so at
// most `max_gateways` ids get their own row; the rest are summed under kOtherGateways (and
// counted), which keeps memory bounded. Thread-safe (one mutex; one Add per acknowledged batch).
#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <string>

namespace uwb::edge {

struct GatewayIngestTotals {
  int64_t samples_accepted = 0;
  int64_t samples_duplicate = 0;
  int64_t samples_rejected = 0;
  int64_t batches = 0;
};

inline constexpr char kOtherGateways[] = "(other)";

class IngestCounters {
 public:
  explicit IngestCounters(size_t max_gateways = 1024) : max_gateways_(max_gateways) {}

  void Add(const std::string& gateway, int64_t accepted, int64_t duplicates, int64_t rejected);
  std::map<std::string, GatewayIngestTotals> Snapshot() const;

 private:
  const size_t max_gateways_;
  mutable std::mutex mu_;
  std::map<std::string, GatewayIngestTotals> by_gateway_;
};

}  // namespace uwb::edge
