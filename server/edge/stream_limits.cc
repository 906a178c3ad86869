#include "server/edge/stream_limits.h"

#include <utility>

#include "absl/strings/str_cat.h"

namespace uwb::edge {

StreamLimits::Slot& StreamLimits::Slot::operator=(Slot&& other) noexcept {
  if (this != &other) {
    if (limits_ != nullptr) limits_->Release(role_);
    limits_ = std::exchange(other.limits_, nullptr);
    role_ = other.role_;
  }
  return *this;
}

StreamLimits::Slot::~Slot() {
  if (limits_ != nullptr) limits_->Release(role_);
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

absl::StatusOr<StreamLimits::Slot> StreamLimits::Acquire(Role role, const char* what) {
  std::lock_guard lock(mu_);
  int& open = open_[static_cast<size_t>(role)];
  if (open >= Max(role)) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "too many streams: ", open, " ", RoleName(role),
        " streams are open, the "
        "most this server allows (--max-streams-",
        RoleName(role), "); ", what, " refused — close an idle one or raise the limit"));
  }
  ++open;
  return Slot(this, role);
}

int StreamLimits::open(Role role) const {
  std::lock_guard lock(mu_);
  return open_[static_cast<size_t>(role)];
}

void StreamLimits::Release(Role role) {
  std::lock_guard lock(mu_);
  --open_[static_cast<size_t>(role)];
}

}  // namespace uwb::edge
