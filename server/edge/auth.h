// Bearer-token authorization for every RPC: a token grants one role; each RPC accepts the set of
// roles its row of the role table names (server/edge/roles.cc). No token -> UNAUTHENTICATED, wrong
// role -> PERMISSION_DENIED. Tokens are loaded once at start-up from a file of "role token [name]"
// lines. The tokens are immutable after construction and the failure log is rate-limited behind a
// mutex, so thread-safe.
#pragma once

#include <initializer_list>
#include <map>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "grpcpp/server_context.h"
#include "server/util/rate_limiter.h"

namespace uwb::edge {

// Metadata the HTTP edge adds to its in-process calls: the HTTP client's "ip:port", so that a
// refusal in a service is logged with the client's address (honoured only on that channel).
inline constexpr std::string_view kHttpPeerMetadata = "uwb-http-peer";
// The caller's address as logs name it: gRPC's peer, or the HTTP client's for the HTTP edge.
std::string PeerOf(const grpc::ServerContextBase& context);

enum class Role { kGateway, kOperator, kViewer };

const char* RoleName(Role role);

// Who may read, on the HTTP edge's own routes (metrics, the push feed, the map's files); the
// RPCs' roles are in the role table.
inline constexpr std::initializer_list<Role> kReaders = {Role::kOperator, Role::kViewer};

// Every role: the HTTP edge authenticates a request with any valid token before it reads the
// body or calls a service, which then checks the route's own roles.
inline constexpr std::initializer_list<Role> kAnyRole = {Role::kGateway, Role::kOperator,
                                                         Role::kViewer};

// OK if `value` (an Authorization header or metadata) holds only bytes a token can have and a
// call can carry: printable ASCII and the space (0x20-0x7E). Otherwise UNAUTHENTICATED naming
// the first other byte in hex and its position, never echoing it. gRPC aborts the process on
// metadata outside that range, so the HTTP edge checks before passing a header on.
absl::Status CheckAuthorizationBytes(std::string_view value);

struct Principal {
  Role role = Role::kViewer;
  std::string name;  // for logs; never the token
  // The token file gave the NAME: it identifies one client (a gateway's id), not a made-up
  // "role@lineN". Only a named principal can be bound to an identity.
  bool named = false;
};

class Authorizer {
 public:
  // Reads "ROLE TOKEN [NAME]" lines, fields separated by blanks; roles gateway, operator,
  // viewer. A line whose first non-blank character is '#' is a comment; elsewhere '#' is an
  // ordinary character (tokens may contain it), so a trailing "# note" is refused as extra
  // fields rather than silently cutting a token. Warns when the file is readable by group or
  // others.
  static absl::StatusOr<Authorizer> FromFile(const std::string& path);
  static Authorizer FromTokens(std::map<std::string, Principal> tokens);
  // Every call is allowed, as an operator named "anonymous" (the demo's --insecure-no-auth).
  static Authorizer AllowAll();

  // Checks the "authorization: Bearer <token>" metadata of a call against the roles the role
  // table allows for its method (PERMISSION_DENIED to everyone for a method without a row). An
  // AllowAll authorizer (--insecure-no-auth) allows every call without looking.
  // Failures are logged (peer, method, reason; never the token), at most one line per reason
  // per second, each with the number left out before it.
  absl::StatusOr<Principal> Authorize(const grpc::ServerContextBase& context) const;
  // The same check for a call from another edge (the HTTP API): `authorization` is the value of
  // its Authorization header (null when absent); `peer` and `method` name the call in logs. A
  // value CheckAuthorizationBytes refuses is refused even by an AllowAll authorizer: no token
  // has such bytes, and the request could not be passed on.
  absl::StatusOr<Principal> AuthorizeHeader(const std::string* authorization,
                                            const std::string& peer, const std::string& method,
                                            absl::Span<const Role> allowed) const;

  bool enabled() const { return enabled_; }

 private:
  absl::Status Fail(const std::string& peer, const std::string& method, const char* reason,
                    absl::Status status) const;

  bool enabled_ = true;
  std::map<std::string, Principal> tokens_;
  // Shared by the copies of one Authorizer (each service holds one), so the limit is global.
  std::shared_ptr<LogRateLimiter> failure_log_ =
      std::make_shared<LogRateLimiter>(std::chrono::seconds(1));
};

}  // namespace uwb::edge
