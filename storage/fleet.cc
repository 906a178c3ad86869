#include "storage/fleet.h"

#include <cmath>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"
#include "storage/internal/context.h"

namespace uwb::storage {
namespace {

using internal::Connection;
using internal::Statement;
using internal::WriteContext;

constexpr char kDeviceColumns[] =
    "SELECT k.id, d.role, d.x_m, d.y_m, d.z_m, d.antenna_delay_ticks, d.created_ns, "
    "d.updated_ns, d.key FROM devices d JOIN device_keys k ON k.key = d.key ";

absl::StatusOr<Device> ReadDeviceRow(const Statement& row) {
  Device device;
  device.id = row.Text(0);
  UWB_ASSIGN_OR_RETURN(device.role, ParseDeviceRole(row.Text(1)));
  if (!row.IsNull(2)) device.position = Position3{row.Double(2), row.Double(3), row.Double(4)};
  device.antenna_delay_ticks = row.OptionalDouble(5);
  device.created_ns = row.Int(6);
  device.updated_ns = row.Int(7);
  return device;
}

// Devices matching `where` (with its one optional text parameter), metadata included.
// `+k.id`: ordering by the bare column lets SQLite walk device_keys' id index, i.e. every id
// ever ingested (millions, from any gateway), to list a registry of a few; the unary + makes it
// scan the registry and sort that instead (a `k.id = ?` lookup still uses the index).
absl::StatusOr<std::vector<Device>> QueryDevices(Connection& db, const std::string& where,
                                                 const std::optional<std::string>& param) {
  UWB_ASSIGN_OR_RETURN(Statement * stmt,
                       db.Prepare(absl::StrCat(kDeviceColumns, where, " ORDER BY +k.id")));
  if (param) stmt->Bind(1, *param);
  std::vector<Device> devices;
  absl::flat_hash_map<int64_t, size_t> by_key;
  for (;;) {
    UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read devices"));
    if (!row) break;
    UWB_ASSIGN_OR_RETURN(Device device, ReadDeviceRow(*stmt));
    by_key[stmt->Int(8)] = devices.size();
    devices.push_back(std::move(device));
  }
  if (devices.empty()) return devices;
  UWB_ASSIGN_OR_RETURN(Statement * meta,
                       db.Prepare("SELECT device_key, name, value FROM device_metadata"));
  for (;;) {
    UWB_ASSIGN_OR_RETURN(bool row, meta->Step("read device metadata"));
    if (!row) break;
    if (auto it = by_key.find(meta->Int(0)); it != by_key.end()) {
      devices[it->second].metadata[meta->Text(1)] = meta->Text(2);
    }
  }
  return devices;
}

absl::Status ValidateDevice(const Device& d) {
  auto bad = [&](const std::string& field, double value, const std::string& expected) {
    return absl::InvalidArgumentError(absl::StrCat("device '", d.id, "': ", field, " = ", value,
                                                   " is not accepted; expected ", expected));
  };
  if (d.id.empty()) {
    return absl::InvalidArgumentError("device id = '' is not accepted; expected a non-empty id");
  }
  if (d.position) {
    if (!std::isfinite(d.position->x_m)) return bad("position.x_m", d.position->x_m, "finite");
    if (!std::isfinite(d.position->y_m)) return bad("position.y_m", d.position->y_m, "finite");
    if (!std::isfinite(d.position->z_m)) return bad("position.z_m", d.position->z_m, "finite");
  }
  if (d.antenna_delay_ticks &&
      (!std::isfinite(*d.antenna_delay_ticks) || *d.antenna_delay_ticks < 0)) {
    return bad("antenna_delay_ticks", *d.antenna_delay_ticks, "a finite total delay >= 0 ticks");
  }
  for (const auto& [name, value] : d.metadata) {
    if (name.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "device '", d.id, "': metadata name = '' is not accepted; expected a non-empty name"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Gateway> ReadGateway(Connection& db, const std::string& id) {
  UWB_ASSIGN_OR_RETURN(
      Statement * stmt,
      db.Prepare("SELECT id, description, created_ns, last_seen_ns FROM gateways WHERE id = ?1"));
  stmt->Bind(1, id);
  UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read gateway"));
  if (!row) return absl::NotFoundError(absl::StrCat("gateway '", id, "' is not registered"));
  Gateway gateway{stmt->Text(0), stmt->Text(1), stmt->Int(2), stmt->OptionalInt(3)};
  stmt->Reset();
  return gateway;
}

}  // namespace

absl::StatusOr<Device> FleetRegistry::UpsertDevice(const Device& device) {
  return WriteDevice(device, Presence::kAny);
}

absl::StatusOr<Device> FleetRegistry::CreateDevice(const Device& device) {
  return WriteDevice(device, Presence::kAbsent);
}

absl::StatusOr<Device> FleetRegistry::UpdateDevice(const Device& device) {
  return WriteDevice(device, Presence::kPresent);
}

absl::StatusOr<Device> FleetRegistry::WriteDevice(const Device& device, Presence required) {
  UWB_RETURN_IF_ERROR(ValidateDevice(device));
  Device stored;
  // A refusal is not a failed write: the task succeeds (writing nothing), so the writer does not
  // roll back and drop its cache of keys; the refusal is returned after.
  absl::Status refused;
  UWB_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    if (required != Presence::kAny) {
      // In the writer's transaction: nothing else writes between this check and the write.
      UWB_ASSIGN_OR_RETURN(std::vector<Device> existing,
                           QueryDevices(w.db, "WHERE k.id = ?1", device.id));
      if (required == Presence::kAbsent && !existing.empty()) {
        refused = absl::AlreadyExistsError(
            absl::StrCat("device '", device.id, "' already exists; use UpdateDevice to change it"));
        return absl::OkStatus();
      }
      if (required == Presence::kPresent && existing.empty()) {
        refused = absl::NotFoundError(absl::StrCat("device '", device.id, "' is not registered"));
        return absl::OkStatus();
      }
    }
    UWB_ASSIGN_OR_RETURN(const int32_t key, w.keys.Device(device.id));
    UWB_ASSIGN_OR_RETURN(
        Statement * upsert,
        w.db.Prepare("INSERT INTO devices (key, role, x_m, y_m, z_m, antenna_delay_ticks, "
                     "created_ns, updated_ns) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?7) "
                     "ON CONFLICT (key) DO UPDATE SET role = excluded.role, x_m = excluded.x_m, "
                     "y_m = excluded.y_m, z_m = excluded.z_m, "
                     "antenna_delay_ticks = excluded.antenna_delay_ticks, "
                     "updated_ns = excluded.updated_ns"));
    upsert->Bind(1, int64_t{key});
    upsert->Bind(2, DeviceRoleName(device.role));
    if (device.position) {
      upsert->Bind(3, device.position->x_m);
      upsert->Bind(4, device.position->y_m);
      upsert->Bind(5, device.position->z_m);
    }
    upsert->Bind(6, device.antenna_delay_ticks);
    upsert->Bind(7, w.now_ns);
    UWB_RETURN_IF_ERROR(upsert->Run("upsert device"));
    UWB_ASSIGN_OR_RETURN(Statement * clear,
                         w.db.Prepare("DELETE FROM device_metadata WHERE device_key = ?1"));
    clear->Bind(1, int64_t{key});
    UWB_RETURN_IF_ERROR(clear->Run("replace device metadata"));
    UWB_ASSIGN_OR_RETURN(
        Statement * meta,
        w.db.Prepare("INSERT INTO device_metadata (device_key, name, value) VALUES (?1, ?2, ?3)"));
    for (const auto& [name, value] : device.metadata) {
      meta->Bind(1, int64_t{key});
      meta->Bind(2, name);
      meta->Bind(3, value);
      UWB_RETURN_IF_ERROR(meta->Run("store device metadata"));
    }
    UWB_ASSIGN_OR_RETURN(std::vector<Device> devices,
                         QueryDevices(w.db, "WHERE k.id = ?1", device.id));
    if (devices.size() != 1) return absl::InternalError("upserted device not found");
    stored = std::move(devices[0]);
    return absl::OkStatus();
  }));
  if (!refused.ok()) return refused;
  return stored;
}

absl::StatusOr<Device> FleetRegistry::GetDevice(const std::string& id) {
  UWB_ASSIGN_OR_RETURN(std::vector<Device> devices,
                       internal::WithReadSnapshot(*context_->readers, [&](Connection& db) {
                         return QueryDevices(db, "WHERE k.id = ?1", id);
                       }));
  if (devices.empty())
    return absl::NotFoundError(absl::StrCat("device '", id, "' is not registered"));
  return std::move(devices[0]);
}

absl::StatusOr<std::vector<Device>> FleetRegistry::ListDevices(std::optional<DeviceRole> role) {
  return internal::WithReadSnapshot(*context_->readers, [&](Connection& db) {
    if (role) return QueryDevices(db, "WHERE d.role = ?1", DeviceRoleName(*role));
    return QueryDevices(db, "", std::nullopt);
  });
}

absl::Status FleetRegistry::DeleteDevice(const std::string& id) {
  return context_->writer->Run([&](WriteContext& w) -> absl::Status {
    UWB_ASSIGN_OR_RETURN(
        Statement * stmt,
        w.db.Prepare(
            "DELETE FROM devices WHERE key = (SELECT key FROM device_keys WHERE id = ?1)"));
    stmt->Bind(1, id);
    UWB_RETURN_IF_ERROR(stmt->Run("delete device"));
    if (sqlite3_changes(w.db.get()) == 0) {
      return absl::NotFoundError(absl::StrCat("device '", id, "' is not registered"));
    }
    return absl::OkStatus();
  });
}

absl::StatusOr<Gateway> FleetRegistry::UpsertGateway(const std::string& id,
                                                     const std::string& description) {
  if (id.empty()) {
    return absl::InvalidArgumentError("gateway id = '' is not accepted; expected a non-empty id");
  }
  Gateway stored;
  UWB_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    UWB_ASSIGN_OR_RETURN(const int32_t key, w.keys.Gateway(id, w.now_ns));
    UWB_ASSIGN_OR_RETURN(Statement * stmt,
                         w.db.Prepare("UPDATE gateways SET description = ?1 WHERE key = ?2"));
    stmt->Bind(1, description);
    stmt->Bind(2, int64_t{key});
    UWB_RETURN_IF_ERROR(stmt->Run("update gateway"));
    UWB_ASSIGN_OR_RETURN(stored, ReadGateway(w.db, id));
    return absl::OkStatus();
  }));
  return stored;
}

absl::StatusOr<Gateway> FleetRegistry::GetGateway(const std::string& id) {
  return internal::WithReadSnapshot(*context_->readers,
                                    [&](Connection& db) { return ReadGateway(db, id); });
}

absl::StatusOr<std::vector<Gateway>> FleetRegistry::ListGateways() {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<std::vector<Gateway>> {
        UWB_ASSIGN_OR_RETURN(
            Statement * stmt,
            db.Prepare("SELECT id, description, created_ns, last_seen_ns FROM gateways "
                       "ORDER BY id"));
        std::vector<Gateway> gateways;
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("list gateways"));
          if (!row) break;
          gateways.push_back({stmt->Text(0), stmt->Text(1), stmt->Int(2), stmt->OptionalInt(3)});
        }
        return gateways;
      });
}

}  // namespace uwb::storage
