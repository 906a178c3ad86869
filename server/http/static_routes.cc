#include "server/http/static_routes.h"

#include <functional>
#include <map>
#include <memory>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "server/http/json.h"
#include "server/http/reply.h"
#include "server/http/static_files.h"

namespace uwb::http {
namespace {

using Req = Request;
using Res = Response;

using edge::kReaders;

// The page loads only its own files and talks only to this server: a script injected through
// data could not load code or send it elsewhere.
constexpr char kPagePolicy[] =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
    "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";
// A floor plan is a user's file (an SVG may hold scripts): never run anything in it.
constexpr char kPlanPolicy[] = "default-src 'none'; style-src 'unsafe-inline'; sandbox";

// True when the request's If-None-Match lists `etag` (or is "*"): the client's copy is current.
bool Matches(const Req& req, std::string_view etag) {
  if (!req.has_header("If-None-Match")) return false;
  for (absl::string_view tag : absl::StrSplit(req.get_header_value("If-None-Match"), ',')) {
    tag = absl::StripAsciiWhitespace(tag);
    absl::ConsumePrefix(&tag, "W/");  // a weak match is enough for GET
    if (tag == "*" || tag == absl::string_view(etag.data(), etag.size())) return true;
  }
  return false;
}

// Serves `bytes` with an ETag, or 304 when the client has them.
void ServeBytes(const Req& req, Res& res, std::string_view etag,
                const std::function<void(Res&)>& set_body) {
  res.set_header("ETag", std::string(etag));
  res.set_header("X-Content-Type-Options", "nosniff");
  if (Matches(req, etag)) {
    res.status = 304;
    return;
  }
  res.status = 200;
  set_body(res);
}

std::string ListOf(const std::map<std::string, const StaticFile*>& files) {
  std::vector<std::string> names;
  for (const auto& [name, file] : files) names.push_back(name);
  return absl::StrJoin(names, ", ");
}

// A reader's token, as GET /metrics and the resource routes ask.
bool Authorized(const edge::Authorizer& auth, const Req& req, Res& res) {
  std::string header;
  absl::StatusOr<edge::Principal> who =
      auth.AuthorizeHeader(AuthorizationOf(req, header), PeerOf(req),
                           absl::StrCat(req.method, " ", req.path), edge::kReaders);
  if (!who.ok()) ReplyError(res, who.status());
  return who.ok();
}

}  // namespace

const char* StaticContentType(const std::string& path) {
  static const std::map<std::string, const char*> kTypes = {
      {".html", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".svg", "image/svg+xml"},
      {".png", "image/png"},
      {".ico", "image/x-icon"},
  };
  const size_t dot = path.rfind('.');
  if (dot != std::string::npos) {
    if (auto t = kTypes.find(path.substr(dot)); t != kTypes.end()) return t->second;
  }
  return "application/octet-stream";
}

void RegisterStaticRoutes(Router& server, const SiteOptions& site, const edge::Authorizer& auth) {
  auto files = std::make_shared<std::map<std::string, const StaticFile*>>();
  for (const StaticFile& f : EmbeddedStaticFiles()) (*files)[std::string(f.path)] = &f;

  auto serve = [files](const std::string& name, const Req& req, Res& res) {
    const auto f = files->find(name);
    if (f == files->end()) {
      return ReplyError(res, absl::NotFoundError(absl::StrCat("the map page has no file '", name,
                                                              "'; it has ", ListOf(*files))));
    }
    const StaticFile& file = *f->second;
    const char* type = StaticContentType(name);
    res.set_header("Cache-Control", "no-cache");  // revalidate: a new server is a new page
    if (absl::StartsWith(type, "text/html")) {
      res.set_header("Content-Security-Policy", kPagePolicy);
      res.set_header("Referrer-Policy", "no-referrer");
    }
    ServeBytes(req, res, file.etag, [&file, type](Res& r) {
      r.set_content(std::string(file.bytes.data(), file.bytes.size()), type);
    });
  };
  server.Get("/", [](const Req&, Res& res) { res.set_redirect("/map/", 302); });
  server.Get("/map", [](const Req&, Res& res) { res.set_redirect("/map/", 302); });
  server.Get("/map/", [serve](const Req& req, Res& res) { serve("index.html", req, res); });
  server.Get(R"(/map/(.+))",
             [serve](const Req& req, Res& res) { serve(req.matches[1], req, res); });

  server.Get("/api/v1/site", [&auth, site](const Req& req, Res& res) {
    if (!Authorized(auth, req, res)) return;
    if (absl::Status s = CheckParams(req, {}); !s.ok()) return ReplyError(res, s);
    ReplyJson(res, 200, SiteJson(site));
  });
  // The plan's ETag: its size and a hash of its bytes, computed once.
  std::string plan_etag;
  if (site.floor_plan) {
    plan_etag = absl::StrCat("\"", site.floor_plan->bytes->size(), "-",
                             std::hash<std::string>()(*site.floor_plan->bytes), "\"");
  }
  server.Get("/api/v1/site/floor-plan", [&auth, site, plan_etag](const Req& req, Res& res) {
    if (!Authorized(auth, req, res)) return;
    if (absl::Status s = CheckParams(req, {}); !s.ok()) return ReplyError(res, s);
    if (!site.floor_plan) {
      return ReplyError(res,
                        absl::NotFoundError("this server has no floor plan: it was started without "
                                            "--http-floor-plan (GET /api/v1/site says so too)"));
    }
    const FloorPlan& plan = *site.floor_plan;
    res.set_header("Cache-Control", "private, no-cache");
    res.set_header("Content-Security-Policy", kPlanPolicy);
    ServeBytes(req, res, plan_etag, [&plan](Res& r) {
      // Streamed from the one copy in memory, never copied per request.
      r.shared_body = plan.bytes;
      r.content_type = plan.content_type;
    });
  });
}

}  // namespace uwb::http
