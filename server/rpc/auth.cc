#include "server/rpc/auth.h"

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace uwb::rpc {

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
  std::map<std::string, Principal> tokens;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream fields(line);
    std::string role_text, token, name;
    if (!(fields >> role_text)) continue;
    fields >> token >> name;
    auto error = [&](const std::string& what) {
      return absl::InvalidArgumentError(absl::StrCat(path, ":", number, ": ", what,
                                                     "; expected lines 'ROLE TOKEN [NAME]' with "
                                                     "ROLE one of gateway, operator, viewer"));
    };
    Principal p;
    if (role_text == "gateway") {
      p.role = Role::kGateway;
    } else if (role_text == "operator") {
      p.role = Role::kOperator;
    } else if (role_text == "viewer") {
      p.role = Role::kViewer;
    } else {
      return error(absl::StrCat("role '", role_text, "' is unknown"));
    }
    if (token.size() < 16) return error("the token is missing or shorter than 16 characters");
    p.name = name.empty() ? absl::StrCat(role_text, "@line", number) : name;
    p.named = !name.empty();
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

absl::StatusOr<Principal> Authorizer::Authorize(const grpc::ServerContextBase& context,
                                                std::initializer_list<Role> allowed) const {
  if (!enabled_) return Principal{Role::kOperator, "anonymous"};
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  constexpr std::string_view kBearer = "Bearer ";
  if (it == metadata.end()) {
    return absl::UnauthenticatedError(
        "no credentials: send the metadata 'authorization: Bearer <token>' (uwbctl --token)");
  }
  const std::string_view value(it->second.data(), it->second.size());
  if (value.substr(0, kBearer.size()) != kBearer) {
    return absl::UnauthenticatedError("the authorization metadata must be 'Bearer <token>'");
  }
  auto token = tokens_.find(std::string(value.substr(kBearer.size())));
  if (token == tokens_.end()) return absl::UnauthenticatedError("the token is not recognised");
  for (Role role : allowed) {
    if (token->second.role == role) return token->second;
  }
  std::vector<std::string> names;
  for (Role role : allowed) names.push_back(RoleName(role));
  return absl::PermissionDeniedError(absl::StrCat("role '", RoleName(token->second.role),
                                                  "' may not call this; it needs ",
                                                  absl::StrJoin(names, " or ")));
}

}  // namespace uwb::rpc
