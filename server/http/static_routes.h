// The live map page and the site plan it draws on. `GET /` redirects to `/map/`; `/map/` and
// `/map/<file>` serve the page's files built into the binary (static_files.h) with their
// content type, `Cache-Control: no-cache` and an ETag (a matching If-None-Match gets 304), and
// need no token: they hold no data, the page asks the API for it with the user's token.
// `GET /api/v1/site` (the floor plan's placement) and `GET /api/v1/site/floor-plan` (its bytes)
// need a reader's token like the other GET routes. Thread-safe.
#pragma once

#include "server/edge/auth.h"
#include "server/http/router.h"
#include "server/http/site.h"

namespace uwb::http {

// Registers the routes above; `auth` must outlive `server`'s handlers.
void RegisterStaticRoutes(Router& server, const SiteOptions& site, const edge::Authorizer& auth);

// The Content-Type the page's file `path` is served with (by its extension).
const char* StaticContentType(const std::string& path);

}  // namespace uwb::http
