#include "server/edge/stream_limits.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "server/core/printable.h"

namespace uwb::edge {

StreamLimits::Slot& StreamLimits::Slot::operator=(Slot&& other) noexcept {
  if (this != &other) {
    if (limits_ != nullptr) limits_->Release(role_, client_);
    limits_ = std::exchange(other.limits_, nullptr);
    role_ = other.role_;
    client_ = std::move(other.client_);
  }
  return *this;
}

StreamLimits::Slot::~Slot() {
  if (limits_ != nullptr) limits_->Release(role_, client_);
}

std::string StreamClient(const Principal& who, bool tokens_checked, const std::string& peer) {
  // Names need not be unique across roles in the token file: the role keeps them apart.
  if (tokens_checked) return absl::StrCat(RoleName(who.role), ":", who.name);
  const size_t colon = peer.rfind(':');
  // "ipv4:HOST:PORT" and "ipv6:[HOST]:PORT" have a port after the last colon; anything else
  // (an in-process channel) is one client as it is.
  if (colon == std::string::npos || peer.find(':') == colon) return peer;
  return peer.substr(0, colon);
}

int StreamLimits::Max(Role role) const {
  switch (role) {
    case Role::kGateway:
      return options_.max_gateway_streams;
    case Role::kOperator:
      return options_.max_operator_streams;
    case Role::kViewer:
      return options_.max_viewer_streams;
  }
  return 0;
}

absl::StatusOr<StreamLimits::Slot> StreamLimits::Acquire(Role role, const std::string& client,
                                                         const char* what) {
  std::lock_guard lock(mu_);
  int& open = open_[static_cast<size_t>(role)];
  if (open >= Max(role)) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "too many streams: ", open, " ", RoleName(role),
        " streams are open, the "
        "most this server allows (--max-streams-",
        RoleName(role), "); ", what, " refused — close an idle one or raise the limit"));
  }
  auto held = by_client_.find(client);
  const int by_this = held == by_client_.end() ? 0 : held->second;
  if (by_this >= options_.max_streams_per_client) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "too many streams for one client: '", Printable(client), "' holds ", by_this,
        " streams, the most one client may hold (--max-streams-per-client); ", what,
        " refused — close an idle one, give each gateway its own token, or raise the limit"));
  }
  ++open;
  ++by_client_[client];
  return Slot(this, role, client);
}

int StreamLimits::open_by(const std::string& client) const {
  std::lock_guard lock(mu_);
  auto held = by_client_.find(client);
  return held == by_client_.end() ? 0 : held->second;
}

int StreamLimits::open(Role role) const {
  std::lock_guard lock(mu_);
  return open_[static_cast<size_t>(role)];
}

void StreamLimits::Release(Role role, const std::string& client) {
  std::lock_guard lock(mu_);
  --open_[static_cast<size_t>(role)];
  auto held = by_client_.find(client);
  if (held != by_client_.end() && --held->second <= 0) by_client_.erase(held);
}

}  // namespace uwb::edge
