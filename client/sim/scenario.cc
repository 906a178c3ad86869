#include "client/sim/scenario.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "absl/strings/str_cat.h"
#include "client/sim/radio.h"
#include "client/sim/rng.h"
#include "server/core/dw1000_time.h"

namespace uwb::sim {
namespace {

constexpr long double kTicksPerNs = kTicksPerSecond / 1e9;

// Shared machinery of both scenarios: makes devices, runs exchanges, numbers the samples.
class Session {
 public:
  Session(const FleetParams& fleet, const RadioParams& radio, uint64_t seed)
      : fleet_(fleet), radio_(radio), rng_(seed) {}

  SimDevice MakeDevice(std::string id, bool is_anchor) {
    SimDevice d;
    d.id = std::move(id);
    d.is_anchor = is_anchor;
    const double total = rng_.Normal(fleet_.delay_mean_ticks, fleet_.delay_spread_ticks);
    // Only the total is observable; split it unevenly so nothing relies on an even split.
    const double tx_share = rng_.Uniform(0.4, 0.6);
    d.tx_delay_ticks = total * tx_share;
    d.rx_delay_ticks = total - d.tx_delay_ticks;
    d.ppm = rng_.Uniform(-fleet_.max_ppm, fleet_.max_ppm);
    d.clock_origin_ticks = static_cast<long double>(rng_.Bits() & kTimestampMask);
    return d;
  }

  // Runs one exchange starting at true time t and records it; returns when the next may start.
  long double Exchange(const SimDevice& a, const SimDevice& b, long double t,
                       const std::function<double(long double)>& distance_m,
                       std::optional<double> nlos_fraction = std::nullopt) {
    ExchangeParams p;
    const double jitter = radio_.reply_jitter_us;
    p.reply1_ticks = SecondsToTicks(1e-6 * (radio_.reply_us + rng_.Uniform(-jitter, jitter)));
    p.reply2_ticks = SecondsToTicks(
        1e-6 * (radio_.reply_us + radio_.reply_asymmetry_us + rng_.Uniform(-jitter, jitter)));
    p.rx_noise_sigma_ticks = radio_.rx_noise_ticks;
    // The phase's share (or the radio's), raised for a device that sees more NLOS.
    double share = nlos_fraction.value_or(radio_.nlos_fraction);
    for (const SimDevice* d : {&a, &b}) {
      if (auto it = radio_.device_nlos_fraction.find(d->id);
          it != radio_.device_nlos_fraction.end()) {
        share = std::max(share, it->second);
      }
    }
    const bool nlos = rng_.Chance(share);
    if (nlos) p.excess_path_m = rng_.Uniform(radio_.nlos_min_m, radio_.nlos_max_m);
    const ExchangeResult r = SimulateExchange(a, b, t, distance_m, p, rng_);

    RangingSample s;
    s.initiator = a.id;
    s.responder = b.id;
    s.timestamps = r.timestamps;
    s.time_ns = ToUnixNs(r.end_ticks);
    s.gateway = radio_.gateway;
    s.seq = ++seq_;
    const double d = std::max(0.1, distance_m(r.end_ticks) + p.excess_path_m);
    const double nlos_loss_db = nlos ? rng_.Uniform(3, 10) : 0.0;
    s.rx_power_dbm = std::round(10.0 * (-40.0 - 20.0 * std::log10(d) - nlos_loss_db)) / 10.0;
    samples_.push_back(std::move(s));
    return r.end_ticks;
  }

  TruthDevice ToTruth(const SimDevice& d) const {
    return {d.id,  d.is_anchor, d.own_clock_delay_ticks(), d.total_delay_ticks(),
            d.ppm, std::nullopt};
  }
  int64_t ToUnixNs(long double t) const {
    return radio_.start_unix_ns + static_cast<int64_t>(std::llround(t / kTicksPerNs));
  }
  long double IntervalTicks() const { return SecondsToTicks(radio_.interval_ms * 1e-3); }

  Rng& rng() { return rng_; }
  std::vector<RangingSample> TakeSamples() { return std::move(samples_); }

 private:
  FleetParams fleet_;
  RadioParams radio_;
  Rng rng_;
  uint64_t seq_ = 0;
  std::vector<RangingSample> samples_;
};

// Anchors spread evenly along the room's perimeter; in 3D they alternate high and low so the
// vertical coordinate is observable.
std::vector<Eigen::Vector3d> AnchorLayout(const SiteParams& site, Rng& rng) {
  const double perimeter = 2 * (site.room_x_m + site.room_y_m);
  std::vector<Eigen::Vector3d> out;
  for (int k = 0; k < site.anchors; ++k) {
    double s = perimeter * k / site.anchors + rng.Uniform(-0.2, 0.2);
    s = std::fmod(s + perimeter, perimeter);
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    if (s < site.room_x_m) {
      p = {s, 0, 0};
    } else if (s < site.room_x_m + site.room_y_m) {
      p = {site.room_x_m, s - site.room_x_m, 0};
    } else if (s < 2 * site.room_x_m + site.room_y_m) {
      p = {2 * site.room_x_m + site.room_y_m - s, site.room_y_m, 0};
    } else {
      p = {0, perimeter - s, 0};
    }
    p.z() = site.three_d ? ((k % 2 == 0) ? site.room_z_m - 0.3 : 0.3) : site.anchor_height_m;
    out.push_back(p);
  }
  return out;
}

// A random-waypoint walk inside the room at constant speed, sampled every `step_s`.
std::vector<Eigen::Vector3d> WalkPath(const SiteParams& site, double step_s, int steps, Rng& rng) {
  double z = site.three_d ? rng.Uniform(0.8, 1.8) : 0.0;
  if (site.tag_height_m) z = *site.tag_height_m;
  auto random_point = [&] {
    return Eigen::Vector3d(rng.Uniform(1, site.room_x_m - 1), rng.Uniform(1, site.room_y_m - 1), z);
  };
  std::vector<Eigen::Vector3d> path;
  Eigen::Vector3d here = random_point();
  Eigen::Vector3d target = random_point();
  const double step_m = site.tag_speed_mps * step_s;
  for (int k = 0; k < steps; ++k) {
    path.push_back(here);
    Eigen::Vector3d to_target = target - here;
    if (to_target.norm() <= step_m) {
      here = target;
      target = random_point();
    } else {
      here += to_target.normalized() * step_m;
    }
  }
  return path;
}

}  // namespace

Simulation SimulateJig(const JigParams& jig, const FleetParams& fleet, const RadioParams& radio,
                       uint64_t seed) {
  Session session(fleet, radio, seed);
  std::vector<SimDevice> devices;
  for (int k = 0; k < jig.devices; ++k) {
    const bool last = k == jig.devices - 1;  // the paper's A0, A1, A2, T0
    devices.push_back(session.MakeDevice(last ? "T0" : absl::StrCat("A", k), !last));
  }
  auto distance = [&](long double) { return jig.distance_m; };
  long double t = 0;
  for (size_t i = 0; i < devices.size(); ++i) {
    for (size_t j = i + 1; j < devices.size(); ++j) {
      for (int n = 0; n < jig.samples_per_pair; ++n) {
        t = session.Exchange(devices[i], devices[j], t, distance) + session.IntervalTicks();
      }
    }
  }
  Simulation out;
  out.samples = session.TakeSamples();
  out.truth.scenario = "jig";
  out.truth.seed = seed;
  out.truth.speed_of_light_mps = kSpeedOfLightAirMps;
  out.truth.jig_distance_m = jig.distance_m;
  for (const SimDevice& d : devices) out.truth.devices.push_back(session.ToTruth(d));
  return out;
}

Simulation SimulateSite(const SiteParams& site, const FleetParams& fleet, const RadioParams& radio,
                        uint64_t seed) {
  Session session(fleet, radio, seed);
  Simulation out;
  out.truth.scenario = "site";
  out.truth.seed = seed;
  out.truth.speed_of_light_mps = kSpeedOfLightAirMps;

  std::vector<SimDevice> anchors;
  const std::vector<Eigen::Vector3d> layout = AnchorLayout(site, session.rng());
  for (int k = 0; k < site.anchors; ++k) {
    anchors.push_back(session.MakeDevice(absl::StrCat("A", k), true));
    out.truth.devices.push_back(session.ToTruth(anchors.back()));
    out.truth.devices.back().position_m = layout[k];
  }
  std::vector<SimDevice> tags;
  for (int k = 0; k < site.tags; ++k) {
    tags.push_back(session.MakeDevice(absl::StrCat("T", k), false));
    out.truth.devices.push_back(session.ToTruth(tags.back()));
  }

  // Phase 1: the anchors range with each other (in-situ calibration data).
  long double t = 0;
  for (int i = 0; i < site.anchors; ++i) {
    for (int j = i + 1; j < site.anchors; ++j) {
      const double d = (layout[i] - layout[j]).norm();
      if (d > site.max_range_m) continue;
      const int n = static_cast<int>(
          session.rng().UniformInt(site.anchor_samples_min, site.anchor_samples_max));
      for (int k = 0; k < n; ++k) {
        t = session.Exchange(
                anchors[i], anchors[j], t, [d](long double) { return d; },
                radio.anchor_nlos_fraction) +
            session.IntervalTicks();
      }
    }
  }

  // Phase 2: every tag epoch, each tag ranges with every anchor in range.
  const double step_s = 1.0 / site.tag_rate_hz;
  const int epochs = static_cast<int>(std::ceil(site.duration_s * site.tag_rate_hz)) + 1;
  const long double phase_start = t + SecondsToTicks(1.0);
  const long double step_ticks = SecondsToTicks(step_s);
  for (int k = 0; k < site.tags; ++k) {
    const std::vector<Eigen::Vector3d> path = WalkPath(site, step_s, epochs + 1, session.rng());
    auto& trajectory = out.truth.trajectories[tags[k].id];
    for (int e = 0; e <= epochs; ++e) {
      trajectory.push_back({session.ToUnixNs(phase_start + e * step_ticks), path[e]});
    }
  }
  const Truth& truth = out.truth;
  for (int e = 0; e < epochs; ++e) {
    long double te = phase_start + e * step_ticks;
    for (const SimDevice& tag : tags) {
      for (int i = 0; i < site.anchors; ++i) {
        auto distance = [&, i](long double when) {
          return (*truth.PositionAt(tag.id, session.ToUnixNs(when)) - layout[i]).norm();
        };
        if (distance(te) > site.max_range_m) continue;
        te = session.Exchange(tag, anchors[i], te, distance, radio.tag_nlos_fraction) +
             SecondsToTicks(200e-6);
      }
    }
  }
  out.samples = session.TakeSamples();
  return out;
}

}  // namespace uwb::sim
