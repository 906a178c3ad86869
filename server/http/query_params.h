// Query parameters of the HTTP API, parsed with errors that name the parameter, the value and
// what is accepted (INVALID_ARGUMENT). Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"

namespace uwb::http {

// A time as RFC 3339 ("2026-12-14T01:30:00Z", "2026-12-14T02:30:00.25+01:00") or as Unix
// nanoseconds ("1765675800000000000"); Unix ns.
absl::StatusOr<int64_t> ParseTimeParam(const std::string& name, const std::string& text);

// A decimal integer in [min, max].
absl::StatusOr<int64_t> ParseIntParam(const std::string& name, const std::string& text, int64_t min,
                                      int64_t max);

}  // namespace uwb::http
