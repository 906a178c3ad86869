// Which tags are in which zones, from their position fixes, with enter/exit events that do not
// flicker when a tag stands on a boundary and its fixes scatter across it.
//
// Per (tag, zone) the state is IN or OUT (OUT for a tag never seen). Two rules suppress flicker:
//  - Hysteresis (margin_m): a tag OUT is a candidate to enter only while it is inside the zone
//    by at least the margin (SignedDistanceM >= margin_m); a tag IN is a candidate to leave only
//    while it is outside by more than the margin (SignedDistanceM < -margin_m). In the band
//    2 x margin wide around the boundary nothing changes, so fix noise well below the margin
//    cannot cross it.
//  - Minimum dwell (min_dwell_ns): a candidate must stay beyond the margin, in every good fix,
//    for at least this long (fix times, not the server's clock) before the event fires; one good
//    fix back within the band cancels it. The event carries the time and position of the first
//    fix of that run (when the tag crossed) and the time it was confirmed.
// Only fixes whose checks passed ("good") count: a flagged fix (suspect, outside the site) is
// ignored, neither starting, confirming nor cancelling a candidate.
// A zone can only be entered if it holds a point margin_m from its boundary.
// Pure; not thread-safe (one owner thread).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "server/core/zones/zone.h"

namespace uwb::zones {

struct HysteresisOptions {
  double margin_m = 0.3;                 // >= 0
  int64_t min_dwell_ns = 1'000'000'000;  // >= 0; 0 fires on the first fix beyond the margin
};

// INVALID_ARGUMENT naming the field for a negative or non-finite value.
absl::Status ValidateHysteresis(const HysteresisOptions& options);

enum class EventKind { kEnter, kExit };
const char* EventKindName(EventKind kind);  // "enter" | "exit"

struct ZoneEvent {
  int64_t id = 0;  // assigned when stored (0: not stored)
  std::string zone;
  std::string tag;
  EventKind kind = EventKind::kEnter;
  int64_t time_ns = 0;       // the first fix beyond the margin: when the tag crossed, Unix ns
  int64_t confirmed_ns = 0;  // the fix that completed the dwell
  double x_m = 0, y_m = 0, z_m = 0;  // the position at time_ns
  friend bool operator==(const ZoneEvent&, const ZoneEvent&) = default;
};

struct Fix {
  std::string tag;
  int64_t time_ns = 0;
  double x_m = 0, y_m = 0, z_m = 0;
  bool good = false;  // the fix's checks passed
};

class Occupancy {
 public:
  explicit Occupancy(HysteresisOptions options) : options_(options) {}

  // Replaces the zones (valid ones, ids unique). States of zones that remain with the same
  // definition are kept; those of removed or redefined zones are dropped without events.
  void SetZones(std::vector<Zone> zones);
  // Marks `tag` IN `zone` without an event (occupancy restored after a restart). Unknown zones
  // are ignored.
  void RestoreInside(const std::string& zone, const std::string& tag);

  // The events this fix confirms: exits first, then enters, each by zone id.
  std::vector<ZoneEvent> Observe(const Fix& fix);

  // (zone, tag) pairs IN now, by zone then tag.
  std::vector<std::pair<std::string, std::string>> Inside() const;
  // The zones `tag` is IN now, by id.
  std::vector<std::string> InsideOf(const std::string& tag) const;
  size_t zones() const { return zones_.size(); }
  // (tag, zone) states held: IN or a pending candidate. OUT without a candidate holds nothing,
  // so memory follows occupancy, not tags x zones.
  size_t states() const;

 private:
  struct State {
    bool inside = false;
    bool pending = false;  // a candidate run beyond the margin is being timed
    int64_t since_ns = 0;  // its first fix
    double x_m = 0, y_m = 0, z_m = 0;
  };
  struct Indexed {
    Zone zone;
    double min_x = 0, max_x = 0, min_y = 0, max_y = 0;  // bounding box: most fixes skip a zone
  };
  // Advances one state; true when its transition is confirmed.
  bool Step(State& state, double signed_distance_m, const Fix& fix) const;

  const HysteresisOptions options_;
  std::vector<Indexed> zones_;  // by id
  // tag -> zone id -> state.
  absl::flat_hash_map<std::string, std::map<std::string, State>> states_;
};

}  // namespace uwb::zones
