// Caps on long-lived calls (ingest and watch streams) per role, so that one kind of client
// cannot take every thread and socket the server has: the stream beyond the cap is refused at
// once with RESOURCE_EXHAUSTED naming the limit and its flag. Thread-safe.
#pragma once

#include <array>
#include <cstdint>
#include <mutex>

#include "absl/status/status.h"
#include "server/edge/auth.h"

namespace uwb::edge {

struct StreamLimitOptions {
  int max_gateway_streams = 256;  // --max-streams-gateway
  int max_operator_streams = 64;  // --max-streams-operator
  int max_viewer_streams = 256;   // --max-streams-viewer
};

class StreamLimits {
 public:
  explicit StreamLimits(StreamLimitOptions options = {}) : options_(options) {}

  // Holds one stream slot of a role while alive.
  class Slot {
   public:
    Slot() = default;
    Slot(Slot&& other) noexcept : limits_(other.limits_), role_(other.role_) {
      other.limits_ = nullptr;
    }
    Slot& operator=(Slot&& other) noexcept;
    ~Slot();

   private:
    friend class StreamLimits;
    Slot(StreamLimits* limits, Role role) : limits_(limits), role_(role) {}
    StreamLimits* limits_ = nullptr;
    Role role_ = Role::kViewer;
  };

  // A slot for a new stream of `role`, or RESOURCE_EXHAUSTED when the role has its maximum.
  absl::StatusOr<Slot> Acquire(Role role, const char* what);
  int open(Role role) const;

 private:
  int Max(Role role) const;
  void Release(Role role);

  const StreamLimitOptions options_;
  mutable std::mutex mu_;
  std::array<int, 3> open_{};  // indexed by Role
};

}  // namespace uwb::edge
