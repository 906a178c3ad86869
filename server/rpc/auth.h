// Bearer-token authorization for every RPC: a token grants one role; each RPC accepts a set of
// roles. No token -> UNAUTHENTICATED, wrong role -> PERMISSION_DENIED. Tokens are loaded once
// at start-up from a file of "role token [name]" lines. Immutable after construction, so
// thread-safe.
#pragma once

#include <initializer_list>
#include <map>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/server_context.h"

namespace uwb::rpc {

enum class Role { kGateway, kOperator, kViewer };

const char* RoleName(Role role);

struct Principal {
  Role role = Role::kViewer;
  std::string name;    // for logs; never the token
  bool named = false;  // the token file gave the name (a named gateway token is bound to it)
};

class Authorizer {
 public:
  // Reads "role token [name]" lines; '#' starts a comment. Roles: gateway, operator, viewer.
  static absl::StatusOr<Authorizer> FromFile(const std::string& path);
  static Authorizer FromTokens(std::map<std::string, Principal> tokens);
  // Every call is allowed, as an operator named "anonymous" (the demo's --insecure-no-auth).
  static Authorizer AllowAll();

  // Checks the "authorization: Bearer <token>" metadata of a call against the allowed roles.
  absl::StatusOr<Principal> Authorize(const grpc::ServerContextBase& context,
                                      std::initializer_list<Role> allowed) const;

  bool enabled() const { return enabled_; }

 private:
  bool enabled_ = true;
  std::map<std::string, Principal> tokens_;
};

}  // namespace uwb::rpc
