#include "client/sim/truth_io.h"

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/json_util.h"
#include "uwb/simulation/v1/simulation.pb.h"

namespace uwb::sim {
namespace {

void ToProto(const Eigen::Vector3d& p, v1::Point* out) {
  out->set_x_m(p.x());
  out->set_y_m(p.y());
  out->set_z_m(p.z());
}

Eigen::Vector3d FromProto(const v1::Point& p) { return {p.x_m(), p.y_m(), p.z_m()}; }

}  // namespace

absl::Status WriteTruthJson(const std::string& path, const Truth& truth) {
  simulation::v1::SimulationTruth proto;
  proto.set_scenario(truth.scenario);
  proto.set_seed(truth.seed);
  proto.set_speed_of_light_mps(truth.speed_of_light_mps);
  proto.set_jig_distance_m(truth.jig_distance_m);
  for (const TruthDevice& d : truth.devices) {
    simulation::v1::SimulatedDevice* out = proto.add_devices();
    out->set_id(d.id);
    out->set_role(d.is_anchor ? "anchor" : "tag");
    out->set_delay_ticks(d.delay_ticks);
    out->set_physical_delay_ticks(d.physical_delay_ticks);
    out->set_ppm(d.ppm);
    if (d.position_m) ToProto(*d.position_m, out->mutable_position());
  }
  for (const auto& [tag, path] : truth.trajectories) {
    simulation::v1::TagTrajectory* out = proto.add_trajectories();
    out->set_tag_id(tag);
    for (const TrajectoryPoint& p : path) {
      simulation::v1::TrajectoryPoint* point = out->add_points();
      point->set_time_ns(p.time_ns);
      ToProto(p.position_m, point->mutable_position());
    }
  }
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string json;
  if (auto s = google::protobuf::util::MessageToJsonString(proto, &json, options); !s.ok()) {
    return absl::InternalError(absl::StrCat("encoding the truth as JSON: ", s.ToString()));
  }
  std::ofstream out(path);
  out << json;
  out.close();
  if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot write '", path, "'"));
  return absl::OkStatus();
}

absl::StatusOr<Truth> ReadTruthJson(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open truth file '", path, "'"));
  std::stringstream text;
  text << in.rdbuf();
  simulation::v1::SimulationTruth proto;
  if (auto s = google::protobuf::util::JsonStringToMessage(text.str(), &proto); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not a simulation truth JSON file: ", s.ToString()));
  }
  Truth truth;
  truth.scenario = proto.scenario();
  truth.seed = proto.seed();
  truth.speed_of_light_mps = proto.speed_of_light_mps();
  truth.jig_distance_m = proto.jig_distance_m();
  for (const simulation::v1::SimulatedDevice& d : proto.devices()) {
    if (d.role() != "anchor" && d.role() != "tag") {
      return absl::InvalidArgumentError(absl::StrCat(path, ": device '", d.id(), "' has role '",
                                                     d.role(), "'; expected anchor or tag"));
    }
    TruthDevice device{d.id(),  d.role() == "anchor", d.delay_ticks(), d.physical_delay_ticks(),
                       d.ppm(), std::nullopt};
    if (d.has_position()) device.position_m = FromProto(d.position());
    truth.devices.push_back(std::move(device));
  }
  for (const simulation::v1::TagTrajectory& t : proto.trajectories()) {
    auto& path = truth.trajectories[t.tag_id()];
    for (const simulation::v1::TrajectoryPoint& p : t.points()) {
      path.push_back({p.time_ns(), FromProto(p.position())});
    }
  }
  return truth;
}

}  // namespace uwb::sim
