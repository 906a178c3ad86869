#include "server/http/query_params.h"

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "server/core/printable.h"

namespace uwb::http {

absl::StatusOr<int64_t> ParseTimeParam(const std::string& name, const std::string& text) {
  int64_t ns = 0;
  if (!text.empty() && text.find_first_not_of("-0123456789") == std::string::npos) {
    if (absl::SimpleAtoi(text, &ns)) return ns;
  } else {
    absl::Time t;
    std::string why;
    if (absl::ParseTime(absl::RFC3339_full, text, &t, &why)) {
      // Beyond int64 ns (years before 1678 or after 2262) the conversion saturates.
      if (t >= absl::FromUnixNanos(INT64_MIN) && t <= absl::FromUnixNanos(INT64_MAX)) {
        return absl::ToUnixNanos(t);
      }
    }
  }
  return absl::InvalidArgumentError(
      absl::StrCat("query parameter ", Printable(name), "='", Printable(text),
                   "' is not a time; use RFC 3339 (2026-12-14T01:30:00Z, "
                   "2026-12-14T02:30:00.5+01:00) or Unix nanoseconds (1765675800000000000), "
                   "within years 1678..2262"));
}

absl::StatusOr<int64_t> ParseIntParam(const std::string& name, const std::string& text, int64_t min,
                                      int64_t max) {
  int64_t value = 0;
  if (!absl::SimpleAtoi(text, &value) || value < min || value > max) {
    return absl::InvalidArgumentError(
        absl::StrCat("query parameter ", Printable(name), "='", Printable(text),
                     "' is not accepted; use an integer in ", min, "..", max));
  }
  return value;
}

}  // namespace uwb::http
