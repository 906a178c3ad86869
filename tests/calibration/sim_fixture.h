// Test and evaluation helpers: feeds a simulation into a CalibrationDataset through a Reference
// and scores calibration results against the simulator's ground truth. Header-only; pure.
#pragma once

#include <cmath>
#include <string>

#include "client/sim/scenario.h"
#include "client/sim/truth.h"
#include "server/core/calibration/calibration.h"
#include "server/core/calibration/dataset.h"
#include "server/core/calibration/reference.h"

namespace uwb::calibration::simfix {

inline DevicePositions SurveyedPositions(const sim::Truth& truth) {
  DevicePositions out;
  for (const sim::TruthDevice& d : truth.devices) {
    if (d.position_m) out[d.id] = *d.position_m;
  }
  return out;
}

inline CalibrationDataset FeedDataset(const sim::Simulation& sim, const Reference& reference) {
  CalibrationDataset dataset;
  for (const RangingSample& s : sim.samples) {
    dataset.Add(s.initiator, s.responder, ComputeIntervals(s.timestamps),
                reference.DistanceM(s.initiator, s.responder));
  }
  dataset.Shrink();
  return dataset;
}

// RMS over the result's devices of (estimated - true own-clock total delay), ticks.
inline double DelayRmsTicks(const CalibrationResult& result, const sim::Truth& truth) {
  double sum = 0;
  for (const DeviceDelay& d : result.devices) {
    const double e = d.delay_ticks - truth.Find(d.id)->delay_ticks;
    sum += e * e;
  }
  return std::sqrt(sum / static_cast<double>(result.devices.size()));
}

inline double MaxAbsPairErrorM(const CalibrationResult& result) {
  double worst = 0;
  for (const PairReport& p : result.pairs) worst = std::max(worst, std::abs(p.mean_error_after_m));
  return worst;
}

// The acceptance site: 20 anchors on the walls of the default 20 x 15 m room, no tags, 30-300
// samples per anchor pair, 10 % NLOS exchanges with 0.1-1 m excess path.
inline sim::Simulation AcceptanceSite(uint64_t seed) {
  sim::SiteParams site;
  site.anchors = 20;
  site.tags = 0;
  site.anchor_samples_min = 30;
  site.anchor_samples_max = 300;
  sim::RadioParams radio;
  radio.nlos_fraction = 0.1;
  radio.nlos_min_m = 0.1;
  radio.nlos_max_m = 1.0;
  return sim::SimulateSite(site, sim::FleetParams{}, radio, seed);
}

}  // namespace uwb::calibration::simfix
