#include "server/http/reply.h"

#include <algorithm>
#include <cstring>
#include <set>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "server/http/json.h"

namespace uwb::http {

void ReplyJson(httplib::Response& res, int status, const std::string& json) {
  res.status = status;
  res.set_content(json, "application/json");
}

void ReplyError(httplib::Response& res, const absl::Status& status) {
  if (status.code() == absl::StatusCode::kUnauthenticated) {
    res.set_header("WWW-Authenticate", "Bearer");
  }
  ReplyJson(res, HttpStatusOf(status.code()), ErrorJson(status));
}

const std::string* AuthorizationOf(const httplib::Request& req, std::string& storage) {
  if (!req.has_header("Authorization")) return nullptr;
  storage = req.get_header_value("Authorization");
  return &storage;
}

absl::Status CheckParams(const httplib::Request& req, std::initializer_list<const char*> accepted,
                         std::initializer_list<const char*> repeatable) {
  // From the target's query only: httplib also files the fields of a form-encoded body under
  // params (curl -d sends that content type with a JSON body).
  const size_t question = req.target.find('?');
  if (question == std::string::npos) return absl::OkStatus();
  const auto in = [](std::initializer_list<const char*> names, const std::string& name) {
    return std::any_of(names.begin(), names.end(), [&](const char* n) { return name == n; });
  };
  std::set<std::string> seen;
  for (absl::string_view field :
       absl::StrSplit(absl::string_view(req.target).substr(question + 1), '&', absl::SkipEmpty())) {
    const std::string name(field.substr(0, field.find('=')));
    if (!in(accepted, name)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "query parameter '", name, "' is not accepted by ", req.method, " ", req.path,
          accepted.size() == 0 ? "; it takes none"
                               : absl::StrCat("; accepted: ", absl::StrJoin(accepted, ", "))));
    }
    // A second value would otherwise be dropped without a word (the first one wins).
    if (!seen.insert(name).second && !in(repeatable, name)) {
      return absl::InvalidArgumentError(
          absl::StrCat("query parameter '", name, "' is given more than once; give it once"));
    }
  }
  return absl::OkStatus();
}

std::string PeerOf(const httplib::Request& req) {
  return absl::StrCat(req.remote_addr, ":", req.remote_port);
}

}  // namespace uwb::http
