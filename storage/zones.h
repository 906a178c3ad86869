// Zones (geofencing) in the store: the operator's polygons, the enter/exit events the zone
// monitor confirms, and who is in which zone now (so a restarted server resumes without
// entering everyone again). Writes go through the writer thread; reads use pooled readers.
// The zone and event types are the pure core's (server/core/zones/). Thread-safe.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/core/zones/occupancy.h"
#include "server/core/zones/zone.h"

namespace uwb::storage {

namespace internal {
struct StoreContext;
}

struct ZoneOccupant {
  std::string zone;
  std::string tag;
  int64_t since_ns = 0;  // the enter event's time_ns
  friend bool operator==(const ZoneOccupant&, const ZoneOccupant&) = default;
};

struct ZoneEventQuery {
  std::string zone;                                       // empty: every zone
  std::string tag;                                        // empty: every tag
  int64_t from_ns = std::numeric_limits<int64_t>::min();  // from_ns <= time_ns < to_ns
  int64_t to_ns = std::numeric_limits<int64_t>::max();
  int64_t limit = 0;  // at most this many, oldest first; <= 0: all
  // Only events after this one in (time_ns, id) order: where the previous page ended.
  std::optional<std::pair<int64_t, int64_t>> after;
};

struct ZonePage {
  std::vector<zones::ZoneRecord> zones;
  std::optional<std::string> next_after;  // set when more zones follow: the last id of this page
};

class ZoneStore {
 public:
  explicit ZoneStore(internal::StoreContext* context) : context_(context) {}

  // INVALID_ARGUMENT (zones::ValidateZone's message), ALREADY_EXISTS for a taken id,
  // RESOURCE_EXHAUSTED when zones::kMaxZones exist. Nothing is stored on an error.
  absl::StatusOr<zones::ZoneRecord> CreateZone(const zones::Zone& zone);
  // Every zone by id, with its occupants.
  absl::StatusOr<std::vector<zones::ZoneRecord>> ListZones();
  // One page of the same: at most `limit` (>= 1) zones with ids after `after` (empty: from the
  // first). What requests from outside read, so that no answer holds every vertex of the site.
  absl::StatusOr<ZonePage> ReadZonePage(const std::string& after, int64_t limit);
  // NOT_FOUND when absent. Its occupancy goes with it; its events stay (history).
  absl::Status DeleteZone(const std::string& id);

  // Stores the events in order in one transaction and applies them to the occupancy (an enter
  // adds the tag to its zone, an exit removes it; an event of a zone deleted meanwhile is
  // stored but changes no occupancy). Sets each event's id. INVALID_ARGUMENT (nothing stored)
  // for an empty zone or tag or non-finite coordinates.
  absl::Status AppendEvents(std::vector<zones::ZoneEvent>& events);
  // Events matching the query by time_ns, then id.
  absl::StatusOr<std::vector<zones::ZoneEvent>> ListEvents(const ZoneEventQuery& query);
  // Who is in which zone now, by zone then tag.
  absl::StatusOr<std::vector<ZoneOccupant>> ListOccupancy();

 private:
  internal::StoreContext* context_;
};

}  // namespace uwb::storage
