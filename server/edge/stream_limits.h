// Caps on long-lived calls (ingest and watch streams) per role, so that one kind of client
// cannot take every thread and socket the server has, and per client within a role, so that one
// gateway (one token) cannot take every slot its role has and lock the others out: the stream
// beyond a cap is refused at once with RESOURCE_EXHAUSTED naming the limit and its flag.
// Thread-safe.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>

#include "absl/status/status.h"
#include "server/edge/auth.h"

namespace uwb::edge {

struct StreamLimitOptions {
  int max_gateway_streams = 256;  // --max-streams-gateway
  int max_operator_streams = 64;  // --max-streams-operator
  int max_viewer_streams = 256;   // --max-streams-viewer
  // Streams one client may hold at once (--max-streams-per-client): a token, or without tokens
  // (--insecure-no-auth) a peer address. A quarter of the gateways' share by default, so a site
  // can run many gateways on one token while a hoarder leaves three quarters to the others.
  int max_streams_per_client = 64;
};

// Who a stream belongs to for the per-client cap: the principal's role and name when tokens are
// checked ("gateway:gw-7"; a token without a name is its own, "gateway@line3"), else the peer's
// address without its port (gRPC's "ipv4:10.0.0.7:51234" -> "ipv4:10.0.0.7").
std::string StreamClient(const Principal& who, bool tokens_checked, const std::string& peer);

class StreamLimits {
 public:
  explicit StreamLimits(StreamLimitOptions options = {}) : options_(options) {}

  // Holds one stream slot of a role while alive.
  class Slot {
   public:
    Slot() = default;
    Slot(Slot&& other) noexcept
        : limits_(other.limits_), role_(other.role_), client_(std::move(other.client_)) {
      other.limits_ = nullptr;
    }
    Slot& operator=(Slot&& other) noexcept;
    ~Slot();

   private:
    friend class StreamLimits;
    Slot(StreamLimits* limits, Role role, std::string client)
        : limits_(limits), role_(role), client_(std::move(client)) {}
    StreamLimits* limits_ = nullptr;
    Role role_ = Role::kViewer;
    std::string client_;
  };

  // A slot for a new stream of `role` held by `client` (StreamClient), or RESOURCE_EXHAUSTED
  // when the role or the client has its maximum.
  absl::StatusOr<Slot> Acquire(Role role, const std::string& client, const char* what);
  int open(Role role) const;
  int open_by(const std::string& client) const;

 private:
  int Max(Role role) const;
  void Release(Role role, const std::string& client);

  const StreamLimitOptions options_;
  mutable std::mutex mu_;
  std::array<int, 3> open_{};             // indexed by Role
  std::map<std::string, int> by_client_;  // clients holding at least one stream
};

}  // namespace uwb::edge
