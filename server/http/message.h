// One HTTP request as the routes see it and the reply they build, independent of the transport
// (listener.h) that read the one and writes the other. Plain values; not thread-safe.
#pragma once

#include <cstddef>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"

namespace uwb::http {

using Fields = std::vector<std::pair<std::string, std::string>>;

struct Request {
  std::string method;  // "GET", "POST", ...
  std::string target;  // as sent: the path and the query, still percent-encoded
  std::string path;    // the target's path, percent-decoded
  Fields params;       // the target's query, decoded ('+' is a space), in order
  Fields headers;      // names as sent; lookups ignore case
  std::string body;
  std::string remote_addr;
  int remote_port = 0;
  std::vector<std::string> matches;  // the route pattern's match: [0] the path, [1...] its groups

  bool has_header(std::string_view name) const;
  // The first value of a header, or "" when absent.
  std::string get_header_value(std::string_view name) const;
  bool has_param(std::string_view name) const;
  size_t get_param_value_count(std::string_view name) const;
  // The k-th value of a query parameter, or "" when it has fewer.
  std::string get_param_value(std::string_view name, size_t k = 0) const;
};

// A body the transport writes piece by piece as it is produced (the Server-Sent Events feed).
// `next` runs on a thread of its own and may block; it appends the next piece to `out` and
// returns false once the body is complete. `done` runs once at the end, whether the body was
// complete or the client went away (`complete` says which).
struct StreamedBody {
  std::function<bool(std::string& out)> next;
  std::function<void(bool complete)> done;
};

struct Response {
  int status = 200;
  Fields headers;
  std::string content_type;
  std::string body;
  // Instead of `body`: bytes shared by every reply that sends them (an embedded floor plan).
  std::shared_ptr<const std::string> shared_body;
  // Instead of either: a body of unknown length, sent chunked.
  std::optional<StreamedBody> stream;

  void set_header(std::string name, std::string value);
  void set_content(std::string text, std::string type);
  void set_redirect(const std::string& location, int redirect_status);
  bool has_header(std::string_view name) const;
};

// The target of a request line split into its decoded path and query. INVALID_ARGUMENT when it
// is not an origin-form target ("/..."), or a percent escape is malformed or decodes to a NUL.
struct Target {
  std::string path;
  Fields params;
};
absl::StatusOr<Target> ParseTarget(std::string_view target);

}  // namespace uwb::http
