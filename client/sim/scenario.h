// The simulator's scenarios. `jig`: N devices, every pair ranged n times at one known distance
// (the paper's setup: 4 devices, 2 m, 900 samples). `site`: anchors at surveyed positions
// ranging with each other, then tags walking random paths ranging with the anchors in range.
// Deterministic given the seed. Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "client/sim/truth.h"
#include "server/core/antenna_delay.h"
#include "server/core/ranging_sample.h"

namespace uwb::sim {

// How the simulated hardware varies from unit to unit.
struct FleetParams {
  double delay_mean_ticks = kDefaultTotalDelayTicks;  // total T_d
  double delay_spread_ticks = 40;                     // sigma of T_d across units
  double max_ppm = 20;                                // crystal offsets uniform in +-max_ppm
};

// How each exchange is run and observed.
struct RadioParams {
  double reply_us = 300;            // responder's reply time (poll_rx -> resp_tx)
  double reply_asymmetry_us = 200;  // initiator's reply is longer by this much
  double reply_jitter_us = 20;      // uniform +- jitter on each reply
  double rx_noise_ticks = 8;        // sigma of every RX timestamp (ranging sigma ~2.3 cm)
  double nlos_fraction = 0;         // share of exchanges with a blocked direct path
  double nlos_min_m = 0.1;          // NLOS excess path, uniform in [min, max]
  double nlos_max_m = 1.0;
  // Per device id: an exchange involving the device is NLOS with this share instead, when it
  // is larger than nlos_fraction (e.g. one anchor mounted behind a pillar). Empty: none.
  std::map<std::string, double> device_nlos_fraction;
  // Per phase of a site: anchor-anchor (calibration) and tag-anchor (live) exchanges; unset:
  // nlos_fraction.
  std::optional<double> anchor_nlos_fraction;
  std::optional<double> tag_nlos_fraction;
  double interval_ms = 10;  // gap between consecutive exchanges of one pair
  int64_t start_unix_ns = 1767225600LL * 1000000000LL;  // 2026-01-01T00:00:00Z
  std::string gateway = "gw-1";
};

struct JigParams {
  int devices = 4;
  double distance_m = 2.0;
  int samples_per_pair = 900;
};

struct SiteParams {
  int anchors = 8;
  int tags = 2;
  bool three_d = false;
  double room_x_m = 20, room_y_m = 15, room_z_m = 3;
  int anchor_samples_min = 100;  // per anchor pair, uniform in [min, max]
  int anchor_samples_max = 100;
  double duration_s = 30;  // of the tag phase
  double tag_rate_hz = 10;
  double tag_speed_mps = 1.0;
  double max_range_m = 60;     // pairs farther apart do not range
  double anchor_height_m = 0;  // 2D only: the z of every anchor
  // Every tag walks at this z; unset: 0 in 2D, uniform in [0.8, 1.8] m per tag in 3D.
  std::optional<double> tag_height_m;
};

struct Simulation {
  std::vector<RangingSample> samples;  // in time order
  Truth truth;
};

Simulation SimulateJig(const JigParams& jig, const FleetParams& fleet, const RadioParams& radio,
                       uint64_t seed);
Simulation SimulateSite(const SiteParams& site, const FleetParams& fleet, const RadioParams& radio,
                        uint64_t seed);

}  // namespace uwb::sim
