// The fleet registry: devices (anchors and tags, with surveyed position, programmed antenna
// delay and free-form metadata) and gateways. Writes go through the store's writer thread;
// reads use pooled reader connections. Thread-safe.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/core/fleet.h"

namespace uwb::storage {

namespace internal {
struct StoreContext;
}

class FleetRegistry {
 public:
  explicit FleetRegistry(internal::StoreContext* context) : context_(context) {}

  // Inserts or replaces everything but created_ns (metadata is replaced as a whole).
  // INVALID_ARGUMENT for an empty id or a non-finite position / delay.
  absl::StatusOr<Device> UpsertDevice(const Device& device);
  // The same, but only a new device (ALREADY_EXISTS otherwise) or only an existing one
  // (NOT_FOUND otherwise): checked and written in one transaction, so of two concurrent
  // creates of one id exactly one succeeds.
  absl::StatusOr<Device> CreateDevice(const Device& device);
  absl::StatusOr<Device> UpdateDevice(const Device& device);
  absl::StatusOr<Device> GetDevice(const std::string& id);  // NOT_FOUND
  absl::StatusOr<std::vector<Device>> ListDevices(std::optional<DeviceRole> role = std::nullopt);
  // NOT_FOUND when absent. Its samples and positions stay (they are history).
  absl::Status DeleteDevice(const std::string& id);

  // Inserts or updates the description; gateways are also registered by their first batch.
  absl::StatusOr<Gateway> UpsertGateway(const std::string& id, const std::string& description);
  absl::StatusOr<Gateway> GetGateway(const std::string& id);  // NOT_FOUND
  absl::StatusOr<std::vector<Gateway>> ListGateways();

 private:
  enum class Presence { kAny, kAbsent, kPresent };  // what the write requires of the device
  absl::StatusOr<Device> WriteDevice(const Device& device, Presence required);

  internal::StoreContext* context_;
};

}  // namespace uwb::storage
