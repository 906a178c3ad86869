// Test support shared by the MQTT broker tests and mqtt_bench: a simulated site's surveyed
// anchors registered in a server's store (so its tracker positions the tags). Header-only.
#pragma once

#include "absl/status/status.h"
#include "client/sim/scenario.h"
#include "storage/store.h"

namespace uwb::test {

inline absl::Status RegisterAnchors(storage::Store& store, const sim::Simulation& sim) {
  for (const sim::TruthDevice& d : sim.truth.devices) {
    if (!d.is_anchor) continue;
    Device device;
    device.id = d.id;
    device.role = DeviceRole::kAnchor;
    device.position = Position3{d.position_m->x(), d.position_m->y(), d.position_m->z()};
    if (auto s = store.fleet().UpsertDevice(device); !s.ok()) return s.status();
  }
  return absl::OkStatus();
}

}  // namespace uwb::test
