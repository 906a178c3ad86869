// The routes of the HTTP listener: a method and a path pattern (a regular expression the whole
// decoded path must match) to a handler. The transport asks it twice per request: Admit, with
// the head only, before the body is read (authentication before any work); then Handle. Routes
// are added before the listener starts and never after; then it is thread-safe.
#pragma once

#include <functional>
#include <optional>
#include <regex>
#include <string>
#include <vector>

#include "server/http/message.h"

namespace uwb::http {

using Handler = std::function<void(const Request&, Response&)>;
// A reply that ends the request before its body is read, or nullopt to go on.
using AdmitHook = std::function<std::optional<Response>(const Request&)>;

class Router {
 public:
  // Handlers run on the listener's worker pool; `inline_route` ones (cheap and never blocking:
  // /healthz) on its network thread, so that they answer while every worker is busy.
  void Get(const std::string& pattern, Handler handler, bool inline_route = false);
  void Post(const std::string& pattern, Handler handler);
  void Put(const std::string& pattern, Handler handler);
  void Delete(const std::string& pattern, Handler handler);
  void SetAdmit(AdmitHook hook) { admit_ = std::move(hook); }

  std::optional<Response> Admit(const Request& req) const;
  // True when `req` (its method and path) goes to an inline route.
  bool IsInline(const Request& req) const;
  // Runs the route `req` names (filling req.matches); 404 naming the method and path when none
  // does, 405 when the path exists for other methods. A handler's exception becomes a 500.
  Response Handle(Request& req) const;

 private:
  struct Route {
    std::string method;
    std::regex pattern;
    Handler handler;
    bool inline_route = false;
  };
  void Add(std::string method, const std::string& pattern, Handler handler, bool inline_route);
  const Route* Find(const Request& req, std::smatch* match) const;

  std::vector<Route> routes_;
  AdmitHook admit_;
};

}  // namespace uwb::http
