#include "server/edge/auth.h"

#include <sys/stat.h>

#include <cstdio>
#include <fstream>
#include <optional>
#include <sstream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/core/printable.h"
#include "server/edge/call_method.h"
#include "server/edge/roles.h"
#include "server/util/log.h"

namespace uwb::edge {
namespace {

// Tokens are passwords: a file other local users can read leaks every role. Loud, but not
// fatal, so a deployment that shares the file on purpose (a group of admins) still starts.
void WarnIfShared(const std::string& path) {
  struct stat st {};
  if (stat(path.c_str(), &st) != 0 || (st.st_mode & 077) == 0) return;
  char mode[8];
  std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
  Log(LogLevel::kWarning, "auth.token_file_readable_by_others",
      {{"path", path},
       {"mode", std::string(mode)},
       {"fix", absl::StrCat("chmod 600 ", path,
                            " (tokens grant roles; only the server's user "
                            "should read them)")}});
}

}  // namespace

const char* RoleName(Role role) {
  switch (role) {
    case Role::kGateway:
      return "gateway";
    case Role::kOperator:
      return "operator";
    case Role::kViewer:
      return "viewer";
  }
  return "?";
}

absl::StatusOr<Authorizer> Authorizer::FromFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open the token file '", path, "'"));
  WarnIfShared(path);
  std::map<std::string, Principal> tokens;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    auto error = [&](const std::string& what) {
      return absl::InvalidArgumentError(absl::StrCat(path, ":", number, ": ", what,
                                                     "; expected lines 'ROLE TOKEN [NAME]' with "
                                                     "ROLE one of gateway, operator, viewer"));
    };
    std::istringstream stream(line);
    std::vector<std::string> fields;
    for (std::string field; stream >> field;) fields.push_back(field);
    if (fields.empty() || fields[0][0] == '#') continue;
    if (fields.size() > 3) {
      // Never echo the fields: one of them is probably a token.
      return error(absl::StrCat(fields.size(),
                                " fields where at most 3 are accepted (comments "
                                "go on their own line, starting with '#')"));
    }
    const std::string& role_text = fields[0];
    const std::string token = fields.size() > 1 ? fields[1] : "";
    Principal p;
    if (role_text == "gateway") {
      p.role = Role::kGateway;
    } else if (role_text == "operator") {
      p.role = Role::kOperator;
    } else if (role_text == "viewer") {
      p.role = Role::kViewer;
    } else {
      // The file's bytes may be anything: quoted as valid UTF-8 (fuzz finding).
      return error(absl::StrCat("role '", Printable(role_text), "' is unknown"));
    }
    if (token.size() < 16) return error("the token is missing or shorter than 16 characters");
    // A byte no call can carry (gRPC metadata is printable ASCII): no client could ever send the
    // token (fuzz finding). The byte is not shown: it is part of a secret.
    if (!CheckAuthorizationBytes(token).ok()) {
      return error("the token holds a byte that is not printable ASCII (0x21-0x7E)");
    }
    p.named = fields.size() == 3;
    p.name = p.named ? fields[2] : absl::StrCat(role_text, "@line", number);
    if (!tokens.emplace(token, p).second) return error("the token is listed twice");
  }
  if (tokens.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(path, " lists no tokens"));
  }
  return FromTokens(std::move(tokens));
}

Authorizer Authorizer::FromTokens(std::map<std::string, Principal> tokens) {
  Authorizer a;
  a.tokens_ = std::move(tokens);
  return a;
}

Authorizer Authorizer::AllowAll() {
  Authorizer a;
  a.enabled_ = false;
  return a;
}

std::string PeerOf(const grpc::ServerContextBase& context) {
  std::string peer = context.peer();
  // The HTTP edge's calls come over the in-process channel, whose peer gRPC names "unknown";
  // they carry the HTTP client's address. Only there: a remote caller cannot set it.
  if (peer == "unknown") {
    const auto& metadata = context.client_metadata();
    if (auto it = metadata.find(std::string(kHttpPeerMetadata)); it != metadata.end()) {
      peer =
          absl::StrCat("http:", Printable(std::string_view(it->second.data(), it->second.size())));
    }
  }
  return peer;
}

absl::StatusOr<Principal> Authorizer::Authorize(const grpc::ServerContextBase& context) const {
  if (!enabled_) return Principal{Role::kOperator, "anonymous"};
  const std::string method = MethodOf(context);
  const std::vector<Role>* allowed = RolesFor(method);
  if (allowed == nullptr) {
    return Fail(PeerOf(context), method, "no_role_row",
                absl::PermissionDeniedError(absl::StrCat("no role may call ", method,
                                                         ": it has no row in the role table")));
  }
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  std::optional<std::string> value;
  if (it != metadata.end()) value.emplace(it->second.data(), it->second.size());
  return AuthorizeHeader(value ? &*value : nullptr, PeerOf(context), method, *allowed);
}

absl::Status CheckAuthorizationBytes(std::string_view value) {
  for (size_t k = 0; k < value.size(); ++k) {
    const auto byte = static_cast<unsigned char>(value[k]);
    if (byte >= 0x20 && byte <= 0x7e) continue;
    char hex[8];
    std::snprintf(hex, sizeof hex, "0x%02X", byte);
    return absl::UnauthenticatedError(
        absl::StrCat("the Authorization header holds the byte ", hex, " at position ", k,
                     "; it must be 'Bearer <token>' in printable ASCII (0x20-0x7E)"));
  }
  return absl::OkStatus();
}

absl::StatusOr<Principal> Authorizer::AuthorizeHeader(const std::string* authorization,
                                                      const std::string& peer,
                                                      const std::string& method,
                                                      absl::Span<const Role> allowed) const {
  if (authorization != nullptr) {
    if (absl::Status bytes = CheckAuthorizationBytes(*authorization); !bytes.ok()) {
      return Fail(peer, method, "bad_bytes", bytes);
    }
  }
  if (!enabled_) return Principal{Role::kOperator, "anonymous"};
  constexpr std::string_view kBearer = "Bearer ";
  if (authorization == nullptr) {
    return Fail(peer, method, "no_credentials",
                absl::UnauthenticatedError("no credentials: send the metadata 'authorization: "
                                           "Bearer <token>' (uwbctl --token)"));
  }
  const std::string_view value(*authorization);
  if (value.substr(0, kBearer.size()) != kBearer) {
    return Fail(peer, method, "not_bearer",
                absl::UnauthenticatedError("the authorization metadata must be 'Bearer <token>'"));
  }
  auto token = tokens_.find(std::string(value.substr(kBearer.size())));
  if (token == tokens_.end()) {
    return Fail(peer, method, "unknown_token",
                absl::UnauthenticatedError("the token is not recognised"));
  }
  for (Role role : allowed) {
    if (token->second.role == role) return token->second;
  }
  std::vector<std::string> names;
  for (Role role : allowed) names.push_back(RoleName(role));
  return Fail(peer, method, "role_not_allowed",
              absl::PermissionDeniedError(absl::StrCat("role '", RoleName(token->second.role),
                                                       "' may not call this; it needs ",
                                                       absl::StrJoin(names, " or "))));
}

absl::Status Authorizer::Fail(const std::string& peer, const std::string& method,
                              const char* reason, absl::Status status) const {
  if (std::optional<int64_t> suppressed = failure_log_->Admit(reason)) {
    Log(LogLevel::kWarning, "auth.failed",
        {{"peer", peer},
         {"method", method},
         {"reason", reason},
         {"code", absl::StatusCodeToString(status.code())},
         {"suppressed_before", *suppressed}});
  }
  return status;
}

}  // namespace uwb::edge
