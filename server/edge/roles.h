// Who may call each RPC of the public API, by its full gRPC method name
// ("/uwb.v1.Fleet/CreateDevice"): the one table the services authorize by
// (Authorizer::Authorize) and the roles test checks against the services' descriptors, so an
// RPC added without a row is refused to everyone and fails that test. Immutable; thread-safe.
#pragma once

#include <string_view>
#include <vector>

#include "server/edge/auth.h"

namespace uwb::edge {

struct RpcRoles {
  std::string_view method;
  std::vector<Role> roles;
};

const std::vector<RpcRoles>& RoleTable();

// The roles allowed to call `method`; nullptr for a method the table does not list.
const std::vector<Role>* RolesFor(std::string_view method);

}  // namespace uwb::edge
