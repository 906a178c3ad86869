// Reads and writes the simulator's ground truth as JSON (the protobuf JSON mapping of
// uwb.simulation.v1.SimulationTruth, field names as in
// proto/uwb/simulation/v1/simulation.proto). The one place where the truth crosses between its
// domain type and protobuf. Thread-safe.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/sim/truth.h"

namespace uwb::sim {

absl::Status WriteTruthJson(const std::string& path, const Truth& truth);
absl::StatusOr<Truth> ReadTruthJson(const std::string& path);

}  // namespace uwb::sim
