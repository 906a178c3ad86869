// Times as people type and read them on the command line: Unix ns (what the API and JSON
// carry), RFC 3339 ("2026-12-13T08:00Z", "2026-12-13T08:00:00.5+01:00", "2026-12-13" for UTC
// midnight) and durations back from now ("10m", "1h30m", "2h"). Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"

namespace uwb::client {

// `flag` names the flag in the error: INVALID_ARGUMENT naming the value and what is accepted.
absl::StatusOr<int64_t> ParseTimeNs(const std::string& flag, const std::string& text);

// A duration before `now_ns` ("10m" -> now - 10 min); negative or unparsable: INVALID_ARGUMENT.
absl::StatusOr<int64_t> ParseAgoNs(const std::string& flag, const std::string& text,
                                   int64_t now_ns);

// "2026-12-13T08:00:00.123Z" (UTC, milliseconds); "-" for 0 (never / unknown).
std::string FormatTimeNs(int64_t ns);

}  // namespace uwb::client
