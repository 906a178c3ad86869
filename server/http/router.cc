#include "server/http/router.h"

#include <exception>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/core/printable.h"
#include "server/http/reply.h"
#include "server/util/log.h"

namespace uwb::http {

void Router::Add(std::string method, const std::string& pattern, Handler handler,
                 bool inline_route) {
  routes_.push_back(Route{std::move(method), std::regex(pattern, std::regex::ECMAScript),
                          std::move(handler), inline_route});
}

void Router::Get(const std::string& pattern, Handler handler, bool inline_route) {
  Add("GET", pattern, std::move(handler), inline_route);
}
void Router::Post(const std::string& pattern, Handler handler) {
  Add("POST", pattern, std::move(handler), false);
}
void Router::Put(const std::string& pattern, Handler handler) {
  Add("PUT", pattern, std::move(handler), false);
}
void Router::Delete(const std::string& pattern, Handler handler) {
  Add("DELETE", pattern, std::move(handler), false);
}

std::optional<Response> Router::Admit(const Request& req) const {
  return admit_ ? admit_(req) : std::nullopt;
}

const Router::Route* Router::Find(const Request& req, std::smatch* match) const {
  // HEAD is GET without the body (the transport leaves it out).
  const std::string& method = req.method == "HEAD" ? std::string("GET") : req.method;
  for (const Route& route : routes_) {
    if (route.method == method && std::regex_match(req.path, *match, route.pattern)) return &route;
  }
  return nullptr;
}

bool Router::IsInline(const Request& req) const {
  std::smatch match;
  const Route* route = Find(req, &match);
  return route != nullptr && route->inline_route;
}

Response Router::Handle(Request& req) const {
  Response res;
  std::smatch match;
  const Route* route = Find(req, &match);
  if (route == nullptr) {
    std::vector<std::string> allowed;
    for (const Route& r : routes_) {
      if (std::regex_match(req.path, match, r.pattern)) allowed.push_back(r.method);
    }
    if (allowed.empty()) {
      ReplyError(res, absl::NotFoundError(absl::StrCat("no resource ", Printable(req.method), " ",
                                                       Printable(req.path),
                                                       "; the routes are listed in the README "
                                                       "(HTTP API)")));
    } else {
      ReplyError(res, absl::UnimplementedError(absl::StrCat(Printable(req.path), " does not take ",
                                                            Printable(req.method), "; it takes ",
                                                            absl::StrJoin(allowed, ", "))));
      res.status = 405;
      res.set_header("Allow", absl::StrJoin(allowed, ", "));
    }
    return res;
  }
  req.matches.assign(match.begin(), match.end());
  try {
    route->handler(req, res);
  } catch (const std::exception& e) {
    Log(LogLevel::kError, "http.handler_failed",
        {{"method", req.method}, {"path", Printable(req.path)}, {"error", e.what()}});
    res = Response();
    ReplyError(res, absl::InternalError(absl::StrCat("the request failed: ", e.what())));
  }
  return res;
}

}  // namespace uwb::http
