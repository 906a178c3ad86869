#include "client/sim/truth.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"

namespace uwb::sim {

const TruthDevice* Truth::Find(const std::string& id) const {
  for (const TruthDevice& d : devices) {
    if (d.id == id) return &d;
  }
  return nullptr;
}

absl::StatusOr<Eigen::Vector3d> Truth::PositionAt(const std::string& id, int64_t time_ns) const {
  if (const TruthDevice* d = Find(id); d != nullptr && d->position_m) return *d->position_m;
  auto it = trajectories.find(id);
  if (it == trajectories.end() || it->second.empty()) {
    return absl::NotFoundError(absl::StrCat("device '", id, "' has no position in the truth"));
  }
  const std::vector<TrajectoryPoint>& path = it->second;
  if (time_ns <= path.front().time_ns) return path.front().position_m;
  if (time_ns >= path.back().time_ns) return path.back().position_m;
  auto after = std::upper_bound(path.begin(), path.end(), time_ns,
                                [](int64_t t, const TrajectoryPoint& p) { return t < p.time_ns; });
  auto before = after - 1;
  const double f = static_cast<double>(time_ns - before->time_ns) /
                   static_cast<double>(after->time_ns - before->time_ns);
  return before->position_m + f * (after->position_m - before->position_m);
}

absl::StatusOr<double> Truth::DistanceM(const std::string& a, const std::string& b,
                                        int64_t time_ns) const {
  if (scenario == "jig") return jig_distance_m;
  UWB_ASSIGN_OR_RETURN(Eigen::Vector3d pa, PositionAt(a, time_ns));
  UWB_ASSIGN_OR_RETURN(Eigen::Vector3d pb, PositionAt(b, time_ns));
  return (pa - pb).norm();
}

}  // namespace uwb::sim
