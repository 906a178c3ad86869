// What the simulator knows and the estimators must recover: every device's true total antenna
// delay and crystal offset, anchor positions, tag trajectories, and the jig distance. Also
// answers "how far apart were A and B at time t", which evaluation needs. Immutable once built;
// safe to share between threads for reading.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"

namespace uwb::sim {

struct TruthDevice {
  std::string id;
  bool is_anchor = true;
  // Total delay T_d = T_tx + T_rx in the device's own clock ticks: the register-level truth a
  // calibration must recover. It differs from the physical delay by the crystal offset
  // (20 ppm of 32.9 k ticks = 0.66 tick), which is exactly what ADS-TWR measures.
  double delay_ticks = 0;
  double physical_delay_ticks = 0;  // the same delay in ticks of true time
  double ppm = 0;
  std::optional<Eigen::Vector3d> position_m;  // anchors of a site; absent for jig and tags
};

struct TrajectoryPoint {
  int64_t time_ns = 0;  // Unix ns
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
};

struct Truth {
  std::string scenario;  // "jig" or "site"
  uint64_t seed = 0;
  double speed_of_light_mps = 0;
  std::vector<TruthDevice> devices;
  double jig_distance_m = 0;                                         // jig only
  std::map<std::string, std::vector<TrajectoryPoint>> trajectories;  // tag id -> path

  const TruthDevice* Find(const std::string& id) const;
  // Where a device was at a time: a surveyed position, or a tag's path interpolated linearly.
  absl::StatusOr<Eigen::Vector3d> PositionAt(const std::string& id, int64_t time_ns) const;
  // The true distance between two devices at a time (the jig distance for a jig).
  absl::StatusOr<double> DistanceM(const std::string& a, const std::string& b,
                                   int64_t time_ns) const;
};

}  // namespace uwb::sim
