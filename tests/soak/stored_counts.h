// What a soak-like run finds in the database after the server stopped, read with SQLite's C
// API (not our store): every sample its gateways sent, counted against what they were told was
// acknowledged, and the calibration jobs by status. Used by the soak and the hostile program.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "tests/soak/workload.h"

namespace uwb::soak {

struct StoredCounts {
  int64_t rows = 0, duplicates = 0, not_acked = 0, acked_missing = 0, foreign = 0;
  std::map<std::string, int64_t> jobs_by_status;
  std::vector<int64_t> jobs_not_final;
  int64_t jobs_missing = 0;  // acknowledged by StartCalibration, absent from the database
  std::string error;
};

// Reads the database at `path` directly; `job_ids` are the jobs StartCalibration acknowledged.
StoredCounts ReadDatabase(const std::string& path, const std::vector<std::unique_ptr<Gateway>>& gws,
                          const std::vector<int64_t>& job_ids);

}  // namespace uwb::soak
