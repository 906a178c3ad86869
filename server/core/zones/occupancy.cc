#include "server/core/zones/occupancy.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace uwb::zones {

absl::Status ValidateHysteresis(const HysteresisOptions& options) {
  if (!std::isfinite(options.margin_m) || options.margin_m < 0) {
    return absl::InvalidArgumentError(absl::StrCat("zone hysteresis margin_m = ", options.margin_m,
                                                   " is not accepted; expected >= 0 metres"));
  }
  if (options.min_dwell_ns < 0) {
    return absl::InvalidArgumentError(absl::StrCat("zone min_dwell_ns = ", options.min_dwell_ns,
                                                   " is not accepted; expected >= 0"));
  }
  return absl::OkStatus();
}

const char* EventKindName(EventKind kind) { return kind == EventKind::kEnter ? "enter" : "exit"; }

void Occupancy::SetZones(std::vector<Zone> zones) {
  std::sort(zones.begin(), zones.end(), [](const Zone& a, const Zone& b) { return a.id < b.id; });
  std::map<std::string, const Zone*> old;
  for (const Indexed& z : zones_) old[z.zone.id] = &z.zone;
  std::map<std::string, bool> kept;  // zone id -> its states survive
  std::vector<Indexed> next;
  for (Zone& zone : zones) {
    auto it = old.find(zone.id);
    kept[zone.id] = it != old.end() && *it->second == zone;
    Indexed indexed;
    indexed.min_x = indexed.max_x = zone.polygon.front().x_m;
    indexed.min_y = indexed.max_y = zone.polygon.front().y_m;
    for (const Vertex& v : zone.polygon) {
      indexed.min_x = std::min(indexed.min_x, v.x_m);
      indexed.max_x = std::max(indexed.max_x, v.x_m);
      indexed.min_y = std::min(indexed.min_y, v.y_m);
      indexed.max_y = std::max(indexed.max_y, v.y_m);
    }
    indexed.zone = std::move(zone);
    next.push_back(std::move(indexed));
  }
  zones_ = std::move(next);
  for (auto tag = states_.begin(); tag != states_.end();) {
    std::map<std::string, State>& by_zone = tag->second;
    for (auto s = by_zone.begin(); s != by_zone.end();) {
      auto k = kept.find(s->first);
      s = k != kept.end() && k->second ? std::next(s) : by_zone.erase(s);
    }
    if (by_zone.empty()) {
      states_.erase(tag++);
    } else {
      ++tag;
    }
  }
}

void Occupancy::RestoreInside(const std::string& zone, const std::string& tag) {
  const bool known = std::any_of(zones_.begin(), zones_.end(),
                                 [&](const Indexed& z) { return z.zone.id == zone; });
  if (known) states_[tag][zone] = State{.inside = true};
}

bool Occupancy::Step(State& state, double d, const Fix& fix) const {
  // IN leaves only from beyond the outer band edge, OUT enters only from beyond the inner one.
  const bool beyond = state.inside ? d < -options_.margin_m : d >= options_.margin_m;
  if (!beyond) {
    state.pending = false;  // back in the band (or on its own side): the run is over
    return false;
  }
  if (!state.pending) {
    state.pending = true;
    state.since_ns = fix.time_ns;
    state.x_m = fix.x_m;
    state.y_m = fix.y_m;
    state.z_m = fix.z_m;
  }
  if (fix.time_ns - state.since_ns < options_.min_dwell_ns) return false;
  state.inside = !state.inside;
  state.pending = false;
  return true;
}

std::vector<ZoneEvent> Occupancy::Observe(const Fix& fix) {
  std::vector<ZoneEvent> exits, enters;
  if (!fix.good) return exits;
  auto tag_states = states_.find(fix.tag);
  for (const Indexed& z : zones_) {
    State* state = nullptr;
    if (tag_states != states_.end()) {
      auto it = tag_states->second.find(z.zone.id);
      if (it != tag_states->second.end()) state = &it->second;
    }
    if (state == nullptr) {
      // OUT and nothing pending: only a fix inside the zone (by the margin, >= 0) matters, and
      // that needs the point inside the bounding box and the height band.
      if (fix.x_m < z.min_x || fix.x_m > z.max_x || fix.y_m < z.min_y || fix.y_m > z.max_y) {
        continue;
      }
      if (z.zone.z_min_m && (fix.z_m < *z.zone.z_min_m || fix.z_m > *z.zone.z_max_m)) continue;
    }
    const double d = SignedDistanceM(z.zone, fix.x_m, fix.y_m, fix.z_m);
    State scratch;
    State& s = state != nullptr ? *state : scratch;
    const bool fired = Step(s, d, fix);
    if (fired) {
      ZoneEvent e;
      e.zone = z.zone.id;
      e.tag = fix.tag;
      e.kind = s.inside ? EventKind::kEnter : EventKind::kExit;
      e.time_ns = s.since_ns;
      e.confirmed_ns = fix.time_ns;
      e.x_m = s.x_m;
      e.y_m = s.y_m;
      e.z_m = s.z_m;
      (s.inside ? enters : exits).push_back(std::move(e));
    }
    const bool hold = s.inside || s.pending;
    if (state == nullptr && hold) {
      states_[fix.tag][z.zone.id] = s;
      tag_states = states_.find(fix.tag);
    } else if (state != nullptr && !hold) {
      tag_states->second.erase(z.zone.id);
      if (tag_states->second.empty()) {
        states_.erase(tag_states);
        tag_states = states_.end();
      }
    }
  }
  for (ZoneEvent& e : enters) exits.push_back(std::move(e));
  return exits;
}

std::vector<std::pair<std::string, std::string>> Occupancy::Inside() const {
  std::vector<std::pair<std::string, std::string>> inside;
  for (const auto& [tag, by_zone] : states_) {
    for (const auto& [zone, state] : by_zone) {
      if (state.inside) inside.emplace_back(zone, tag);
    }
  }
  std::sort(inside.begin(), inside.end());
  return inside;
}

std::vector<std::string> Occupancy::InsideOf(const std::string& tag) const {
  std::vector<std::string> zones;
  auto it = states_.find(tag);
  if (it == states_.end()) return zones;
  for (const auto& [zone, state] : it->second) {
    if (state.inside) zones.push_back(zone);
  }
  return zones;  // by id: the map's order
}

size_t Occupancy::states() const {
  size_t n = 0;
  for (const auto& [tag, by_zone] : states_) n += by_zone.size();
  return n;
}

}  // namespace uwb::zones
