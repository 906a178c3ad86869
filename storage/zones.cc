#include "storage/zones.h"

#include <cmath>
#include <map>
#include <utility>

#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"
#include "storage/internal/context.h"

namespace uwb::storage {
namespace {

using internal::Connection;
using internal::Statement;
using internal::WriteContext;

absl::Status ValidateEvent(size_t index, const zones::ZoneEvent& e) {
  if (e.zone.empty() || e.tag.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("zone event ", index, ": zone = '", e.zone,
                                                   "', tag = '", e.tag,
                                                   "' is not accepted; expected both non-empty"));
  }
  for (const auto& [name, v] :
       {std::pair{"x_m", e.x_m}, std::pair{"y_m", e.y_m}, std::pair{"z_m", e.z_m}}) {
    if (!std::isfinite(v)) {
      return absl::InvalidArgumentError(absl::StrCat("zone event ", index, " (zone '", e.zone,
                                                     "', tag '", e.tag, "'): ", name, " = ", v,
                                                     " is not accepted; expected finite metres"));
    }
  }
  return absl::OkStatus();
}

// The zones after `after` by id (empty: from the first), at most `limit` (<= 0: all), each
// with its vertices and occupants.
absl::StatusOr<std::vector<zones::ZoneRecord>> ReadZones(Connection& db, const std::string& after,
                                                         int64_t limit) {
  // The page's zones, by key; the vertices and occupants are read for those only.
  constexpr char kPage[] = "SELECT key FROM zones WHERE id > ?1 ORDER BY id LIMIT ?2";
  const auto bind_page = [&](Statement* stmt) {
    stmt->Bind(1, after);
    stmt->Bind(2, limit > 0 ? limit : int64_t{-1});
  };
  UWB_ASSIGN_OR_RETURN(Statement * zones,
                       db.Prepare("SELECT key, id, z_min_m, z_max_m, created_ns FROM zones "
                                  "WHERE id > ?1 ORDER BY id LIMIT ?2"));
  bind_page(zones);
  std::vector<zones::ZoneRecord> out;
  std::map<int64_t, size_t> by_key;
  for (;;) {
    UWB_ASSIGN_OR_RETURN(bool row, zones->Step("read zones"));
    if (!row) break;
    zones::ZoneRecord z;
    z.zone.id = zones->Text(1);
    z.zone.z_min_m = zones->OptionalDouble(2);
    z.zone.z_max_m = zones->OptionalDouble(3);
    z.created_ns = zones->Int(4);
    by_key[zones->Int(0)] = out.size();
    out.push_back(std::move(z));
  }
  UWB_ASSIGN_OR_RETURN(Statement * vertices,
                       db.Prepare(absl::StrCat("SELECT zone_key, x_m, y_m FROM zone_vertices "
                                               "WHERE zone_key IN (",
                                               kPage, ") ORDER BY zone_key, idx")));
  bind_page(vertices);
  for (;;) {
    UWB_ASSIGN_OR_RETURN(bool row, vertices->Step("read zone vertices"));
    if (!row) break;
    if (auto it = by_key.find(vertices->Int(0)); it != by_key.end()) {
      out[it->second].zone.polygon.push_back({vertices->Double(1), vertices->Double(2)});
    }
  }
  UWB_ASSIGN_OR_RETURN(Statement * occupants,
                       db.Prepare(absl::StrCat("SELECT zone_key, tag FROM zone_occupancy "
                                               "WHERE zone_key IN (",
                                               kPage, ") ORDER BY zone_key, tag")));
  bind_page(occupants);
  for (;;) {
    UWB_ASSIGN_OR_RETURN(bool row, occupants->Step("read zone occupancy"));
    if (!row) break;
    if (auto it = by_key.find(occupants->Int(0)); it != by_key.end()) {
      out[it->second].occupants.push_back(occupants->Text(1));
    }
  }
  return out;
}

}  // namespace

absl::StatusOr<zones::ZoneRecord> ZoneStore::CreateZone(const zones::Zone& zone) {
  UWB_RETURN_IF_ERROR(zones::ValidateZone(zone));
  zones::ZoneRecord stored{zone, 0, {}};
  UWB_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    UWB_ASSIGN_OR_RETURN(Statement * taken,
                         w.db.Prepare("SELECT count(*), sum(id = ?1) FROM zones"));
    taken->Bind(1, zone.id);
    UWB_ASSIGN_OR_RETURN(bool row, taken->Step("count zones"));
    const int64_t count = row ? taken->Int(0) : 0;
    const bool exists = row && taken->Int(1) > 0;
    taken->Reset();
    if (exists) {
      return absl::AlreadyExistsError(
          absl::StrCat("zone '", zone.id, "' already exists; delete it first to redefine it"));
    }
    if (count >= static_cast<int64_t>(zones::kMaxZones)) {
      return absl::ResourceExhaustedError(absl::StrCat("zone '", zone.id, "': ", count,
                                                       " zones exist, the most accepted; delete "
                                                       "one first"));
    }
    UWB_ASSIGN_OR_RETURN(
        Statement * insert,
        w.db.Prepare(
            "INSERT INTO zones (id, z_min_m, z_max_m, created_ns) VALUES (?1, ?2, ?3, ?4)"));
    insert->Bind(1, zone.id);
    insert->Bind(2, zone.z_min_m);
    insert->Bind(3, zone.z_max_m);
    insert->Bind(4, w.now_ns);
    UWB_RETURN_IF_ERROR(insert->Run("insert zone"));
    const int64_t key = sqlite3_last_insert_rowid(w.db.get());
    UWB_ASSIGN_OR_RETURN(
        Statement * vertex,
        w.db.Prepare(
            "INSERT INTO zone_vertices (zone_key, idx, x_m, y_m) VALUES (?1, ?2, ?3, ?4)"));
    for (size_t k = 0; k < zone.polygon.size(); ++k) {
      vertex->Bind(1, key);
      vertex->Bind(2, static_cast<int64_t>(k));
      vertex->Bind(3, zone.polygon[k].x_m);
      vertex->Bind(4, zone.polygon[k].y_m);
      UWB_RETURN_IF_ERROR(vertex->Run("insert zone vertex"));
    }
    stored.created_ns = w.now_ns;
    return absl::OkStatus();
  }));
  return stored;
}

absl::StatusOr<std::vector<zones::ZoneRecord>> ZoneStore::ListZones() {
  return internal::WithReadSnapshot(*context_->readers,
                                    [](Connection& db) { return ReadZones(db, "", 0); });
}

absl::StatusOr<ZonePage> ZoneStore::ReadZonePage(const std::string& after, int64_t limit) {
  if (limit < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("a zone page's limit = ", limit, " is not accepted; expected at least 1"));
  }
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<ZonePage> {
        // One more than the page: whether another follows.
        UWB_ASSIGN_OR_RETURN(std::vector<zones::ZoneRecord> zones, ReadZones(db, after, limit + 1));
        ZonePage page;
        if (static_cast<int64_t>(zones.size()) > limit) {
          zones.pop_back();
          page.next_after = zones.back().zone.id;
        }
        page.zones = std::move(zones);
        return page;
      });
}

absl::Status ZoneStore::DeleteZone(const std::string& id) {
  return context_->writer->Run([&](WriteContext& w) -> absl::Status {
    // Vertices and occupancy cascade.
    UWB_ASSIGN_OR_RETURN(Statement * stmt, w.db.Prepare("DELETE FROM zones WHERE id = ?1"));
    stmt->Bind(1, id);
    UWB_RETURN_IF_ERROR(stmt->Run("delete zone"));
    if (sqlite3_changes(w.db.get()) == 0) {
      return absl::NotFoundError(absl::StrCat("zone '", id, "' does not exist"));
    }
    return absl::OkStatus();
  });
}

absl::Status ZoneStore::AppendEvents(std::vector<zones::ZoneEvent>& events) {
  for (size_t k = 0; k < events.size(); ++k) UWB_RETURN_IF_ERROR(ValidateEvent(k, events[k]));
  if (events.empty()) return absl::OkStatus();
  std::vector<int64_t> ids;
  UWB_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    ids.clear();  // a task may be retried
    UWB_ASSIGN_OR_RETURN(
        Statement * insert,
        w.db.Prepare("INSERT INTO zone_events (zone, tag, kind, time_ns, confirmed_ns, x_m, y_m, "
                     "z_m) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)"));
    // By the zone's id: an event of a zone deleted meanwhile matches no row.
    UWB_ASSIGN_OR_RETURN(
        Statement * enter,
        w.db.Prepare("INSERT OR REPLACE INTO zone_occupancy (zone_key, tag, since_ns) "
                     "SELECT key, ?2, ?3 FROM zones WHERE id = ?1"));
    UWB_ASSIGN_OR_RETURN(Statement * exit,
                         w.db.Prepare("DELETE FROM zone_occupancy WHERE tag = ?2 AND "
                                      "zone_key = (SELECT key FROM zones WHERE id = ?1)"));
    for (const zones::ZoneEvent& e : events) {
      insert->Bind(1, e.zone);
      insert->Bind(2, e.tag);
      insert->Bind(3, std::string(zones::EventKindName(e.kind)));
      insert->Bind(4, e.time_ns);
      insert->Bind(5, e.confirmed_ns);
      insert->Bind(6, e.x_m);
      insert->Bind(7, e.y_m);
      insert->Bind(8, e.z_m);
      UWB_RETURN_IF_ERROR(insert->Run("insert zone event"));
      ids.push_back(sqlite3_last_insert_rowid(w.db.get()));
      Statement* occupancy = e.kind == zones::EventKind::kEnter ? enter : exit;
      occupancy->Bind(1, e.zone);
      occupancy->Bind(2, e.tag);
      if (e.kind == zones::EventKind::kEnter) occupancy->Bind(3, e.time_ns);
      UWB_RETURN_IF_ERROR(occupancy->Run("update zone occupancy"));
    }
    return absl::OkStatus();
  }));
  for (size_t k = 0; k < events.size(); ++k) events[k].id = ids[k];
  return absl::OkStatus();
}

absl::StatusOr<std::vector<zones::ZoneEvent>> ZoneStore::ListEvents(const ZoneEventQuery& query) {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<std::vector<zones::ZoneEvent>> {
        std::vector<zones::ZoneEvent> out;
        if (query.from_ns >= query.to_ns) return out;
        // One statement per filter combination (cached), so a tag filter uses its index.
        std::string sql =
            "SELECT id, zone, tag, kind, time_ns, confirmed_ns, x_m, y_m, z_m FROM zone_events "
            "WHERE time_ns >= ?1 AND time_ns < ?2";
        if (!query.zone.empty()) sql += " AND zone = ?3";
        if (!query.tag.empty()) sql += " AND tag = ?4";
        if (query.after) sql += " AND (time_ns, id) > (?6, ?7)";
        sql += " ORDER BY time_ns, id LIMIT ?5";
        UWB_ASSIGN_OR_RETURN(Statement * stmt, db.Prepare(sql));
        stmt->Bind(1, query.from_ns);
        stmt->Bind(2, query.to_ns);
        if (!query.zone.empty()) stmt->Bind(3, query.zone);
        if (!query.tag.empty()) stmt->Bind(4, query.tag);
        stmt->Bind(5, query.limit > 0 ? query.limit : int64_t{-1});
        if (query.after) {
          stmt->Bind(6, query.after->first);
          stmt->Bind(7, query.after->second);
        }
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read zone events"));
          if (!row) break;
          zones::ZoneEvent e;
          e.id = stmt->Int(0);
          e.zone = stmt->Text(1);
          e.tag = stmt->Text(2);
          e.kind = stmt->Text(3) == "enter" ? zones::EventKind::kEnter : zones::EventKind::kExit;
          e.time_ns = stmt->Int(4);
          e.confirmed_ns = stmt->Int(5);
          e.x_m = stmt->Double(6);
          e.y_m = stmt->Double(7);
          e.z_m = stmt->Double(8);
          out.push_back(std::move(e));
        }
        return out;
      });
}

absl::StatusOr<std::vector<ZoneOccupant>> ZoneStore::ListOccupancy() {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<std::vector<ZoneOccupant>> {
        UWB_ASSIGN_OR_RETURN(Statement * stmt,
                             db.Prepare("SELECT z.id, o.tag, o.since_ns FROM zone_occupancy o "
                                        "JOIN zones z ON z.key = o.zone_key ORDER BY z.id, o.tag"));
        std::vector<ZoneOccupant> out;
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read zone occupancy"));
          if (!row) break;
          out.push_back({stmt->Text(0), stmt->Text(1), stmt->Int(2)});
        }
        return out;
      });
}

}  // namespace uwb::storage
