// The token files: the server's `--token-file` ("ROLE TOKEN [NAME]" lines,
// edge::Authorizer::FromFile) and the clients' `--token-file` (one token, client::ReadTokenFile),
// both from the same arbitrary bytes. Invariants: errors are INVALID_ARGUMENT in valid UTF-8, and
// the server's name the file and a line of it; every token of an accepted server file authorizes
// with the role (and name) its line gives, and tokens near them that are not in the file do not; a
// token a client reads is what the file holds without the blanks around it, and when a server lists
// that token, a client sending it is authorized.
#include <sys/stat.h>
#include <unistd.h>

#include <cstdint>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "client/connection.h"
#include "server/core/printable.h"
#include "server/edge/auth.h"
#include "tests/fuzz/fuzz_check.h"

namespace {

using uwb::edge::Authorizer;
using uwb::edge::Principal;
using uwb::edge::Role;

const std::string& Dir() {
  static const std::string dir = [] {
    char dir_template[] = "/tmp/uwb-fuzz-tokens-XXXXXX";
    return std::string(mkdtemp(dir_template));
  }();
  return dir;
}

std::string WriteFile(const std::string& name, const std::string& text) {
  const std::string path = Dir() + "/" + name;
  std::ofstream(path, std::ios::binary)
      .write(text.data(), static_cast<std::streamsize>(text.size()));
  chmod(path.c_str(), 0600);  // no "readable by others" warning on every input
  return path;
}

absl::StatusOr<uwb::edge::Principal> Check(const uwb::edge::Authorizer& a,
                                           const std::string& token) {
  const std::string header = "Bearer " + token;
  return a.AuthorizeHeader(
      &header, "fuzz", "/fuzz",
      {uwb::edge::Role::kGateway, uwb::edge::Role::kOperator, uwb::edge::Role::kViewer});
}

bool RoleFromText(const std::string& text, uwb::edge::Role* role) {
  static const std::map<std::string, uwb::edge::Role> roles = {
      {"gateway", uwb::edge::Role::kGateway},
      {"operator", uwb::edge::Role::kOperator},
      {"viewer", uwb::edge::Role::kViewer}};
  auto it = roles.find(text);
  if (it == roles.end()) return false;
  *role = it->second;
  return true;
}

void CheckServerFile(const std::string& text) {
  const std::string path = WriteFile("tokens", text);
  absl::StatusOr<uwb::edge::Authorizer> a = uwb::edge::Authorizer::FromFile(path);
  if (!a.ok()) {
    const std::string message(a.status().message());
    FUZZ_CHECK(a.status().code() == absl::StatusCode::kInvalidArgument, "code %d: %s",
               static_cast<int>(a.status().code()), message.c_str());
    FUZZ_CHECK(uwb::IsValidUtf8(message), "server error not UTF-8");
    FUZZ_CHECK(message.rfind(path + ":", 0) == 0 || message == path + " lists no tokens",
               "error names no line of the file: %s", message.c_str());
    return;
  }
  // Accepted: every line that is not blank or a comment is "ROLE TOKEN [NAME]".
  std::istringstream lines(text);
  std::map<std::string, std::pair<uwb::edge::Role, std::string>> listed;  // token -> role, name
  std::string line;
  for (int number = 1; std::getline(lines, line); ++number) {
    std::istringstream words(line);
    std::vector<std::string> fields;
    for (std::string w; words >> w;) fields.push_back(w);
    if (fields.empty() || fields[0][0] == '#') continue;
    uwb::edge::Role role;
    FUZZ_CHECK(RoleFromText(fields[0], &role) && fields.size() >= 2 && fields.size() <= 3,
               "accepted line %d has %zu fields", number, fields.size());
    listed[fields[1]] = {role,
                         fields.size() == 3 ? fields[2] : absl::StrCat(fields[0], "@line", number)};
  }
  FUZZ_CHECK(!listed.empty(), "a file without tokens was accepted");
  for (const auto& [token, expected] : listed) {
    absl::StatusOr<uwb::edge::Principal> p = Check(*a, token);
    FUZZ_CHECK(p.ok(), "a listed token is refused: %s", p.status().ToString().c_str());
    FUZZ_CHECK(p->role == expected.first, "a token got role %s", uwb::edge::RoleName(p->role));
    FUZZ_CHECK(p->name == expected.second, "a token got name '%s'", p->name.c_str());
    // Tokens that differ from a listed one by a byte are strangers, unless listed themselves.
    for (const std::string& near : {token.substr(0, token.size() - 1), token + "x", " " + token,
                                    token + " ", absl::AsciiStrToUpper(token), std::string()}) {
      if (listed.count(near) > 0) continue;
      FUZZ_CHECK(!Check(*a, near).ok(), "a token not in the file authorizes");
    }
  }
}

void CheckClientFile(const std::string& text) {
  const std::string path = WriteFile("token", text);
  std::string warning;
  absl::StatusOr<std::string> token = uwb::client::ReadTokenFile(path, &warning);
  if (!token.ok()) {
    const std::string message(token.status().message());
    FUZZ_CHECK(token.status().code() == absl::StatusCode::kInvalidArgument, "code %d: %s",
               static_cast<int>(token.status().code()), message.c_str());
    FUZZ_CHECK(uwb::IsValidUtf8(message), "client error not UTF-8");
    FUZZ_CHECK(message.find("--token-file") != std::string::npos, "error names no flag: %s",
               message.c_str());
    return;
  }
  FUZZ_CHECK(*token == absl::StripAsciiWhitespace(text), "the token is not the file's word");
  FUZZ_CHECK(!token->empty(), "an empty token was accepted");
  // The same token in a server's file must let this client in.
  const std::string server_path = WriteFile("server-tokens", "viewer " + *token + "\n");
  absl::StatusOr<uwb::edge::Authorizer> a = uwb::edge::Authorizer::FromFile(server_path);
  if (!a.ok()) return;  // e.g. shorter than the server accepts: refused there, by name
  FUZZ_CHECK(Check(*a, *token).ok(), "a token the client reads is not the one the server lists");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  CheckServerFile(text);
  CheckClientFile(text);
  return 0;
}
