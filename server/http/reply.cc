#include "server/http/reply.h"

#include <algorithm>
#include <cstring>
#include <set>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/core/printable.h"
#include "server/http/json.h"

namespace uwb::http {

void ReplyJson(Response& res, int status, const std::string& json) {
  res.status = status;
  res.set_content(json, "application/json");
}

void ReplyError(Response& res, const absl::Status& status) {
  if (status.code() == absl::StatusCode::kUnauthenticated) {
    res.set_header("WWW-Authenticate", "Bearer");
  }
  ReplyJson(res, HttpStatusOf(status.code()), ErrorJson(status));
}

const std::string* AuthorizationOf(const Request& req, std::string& storage) {
  if (!req.has_header("Authorization")) return nullptr;
  storage = req.get_header_value("Authorization");
  return &storage;
}

absl::Status CheckParams(const Request& req, std::initializer_list<const char*> accepted,
                         std::initializer_list<const char*> repeatable) {
  const auto in = [](std::initializer_list<const char*> names, const std::string& name) {
    return std::any_of(names.begin(), names.end(), [&](const char* n) { return name == n; });
  };
  std::set<std::string> seen;
  for (const auto& [name, value] : req.params) {
    if (!in(accepted, name)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "query parameter '", Printable(name), "' is not accepted by ", req.method, " ",
          Printable(req.path),
          accepted.size() == 0 ? "; it takes none"
                               : absl::StrCat("; accepted: ", absl::StrJoin(accepted, ", "))));
    }
    // A second value would otherwise be dropped without a word (the first one wins).
    if (!seen.insert(name).second && !in(repeatable, name)) {
      return absl::InvalidArgumentError(absl::StrCat("query parameter '", Printable(name),
                                                     "' is given more than once; give it once"));
    }
  }
  return absl::OkStatus();
}

std::string PeerOf(const Request& req) {
  return absl::StrCat(req.remote_addr, ":", req.remote_port);
}

}  // namespace uwb::http
