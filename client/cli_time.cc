#include "client/cli_time.h"

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"

namespace uwb::client {

absl::StatusOr<int64_t> ParseTimeNs(const std::string& flag, const std::string& text) {
  int64_t ns = 0;
  if (absl::SimpleAtoi(text, &ns) && ns >= 0) return ns;
  for (const char* format : {"%Y-%m-%d%ET%H:%M:%E*S%Ez", "%Y-%m-%d%ET%H:%M%Ez", "%Y-%m-%d"}) {
    absl::Time t;
    std::string ignored;
    if (absl::ParseTime(format, text, &t, &ignored)) {
      if (t < absl::UnixEpoch()) break;
      return absl::ToUnixNanos(t);
    }
  }
  return absl::InvalidArgumentError(
      absl::StrCat(flag, ": '", text,
                   "' is not accepted; expected Unix ns (1765612800000000000) or an RFC 3339 "
                   "time after 1970 (2026-12-13T08:00Z, 2026-12-13T08:00:00.5+01:00, 2026-12-13)"));
}

absl::StatusOr<int64_t> ParseAgoNs(const std::string& flag, const std::string& text,
                                   int64_t now_ns) {
  absl::Duration d;
  if (!absl::ParseDuration(text, &d) || d < absl::ZeroDuration() || d == absl::InfiniteDuration()) {
    return absl::InvalidArgumentError(absl::StrCat(
        flag, ": '", text, "' is not accepted; expected a duration such as 30s, 10m, 1h30m"));
  }
  return std::max<int64_t>(0, now_ns - absl::ToInt64Nanoseconds(d));
}

std::string FormatTimeNs(int64_t ns) {
  if (ns == 0) return "-";
  return absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", absl::FromUnixNanos(ns), absl::UTCTimeZone());
}

}  // namespace uwb::client
