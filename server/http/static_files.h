// The map page's static files (server/http/static/), built into the binary: the build runs
// embed_static.cmake, which generates the definition of EmbeddedStaticFiles from the files. The
// bytes are constants of the program; thread-safe.
#pragma once

#include <span>
#include <string_view>

namespace uwb::http {

struct StaticFile {
  std::string_view path;   // relative to static/, e.g. "map.js"
  std::string_view bytes;  // the file's content
  std::string_view etag;   // quoted, e.g. "\"3f2a...\"": a SHA-256 prefix of the bytes
};

// Every embedded file, in the order the build listed them.
std::span<const StaticFile> EmbeddedStaticFiles();

}  // namespace uwb::http
