#include "server/rpc/paging.h"

#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "server/core/printable.h"

namespace uwb::rpc {
namespace {

// Tokens name their kind and version, so a zone token given to a track (or a token of a later
// format) is refused rather than misread.
constexpr absl::string_view kTrackPrefix = "t1.";
constexpr absl::string_view kZonePrefix = "z1.";

absl::Status NotOurs(absl::string_view token) {
  return absl::InvalidArgumentError(
      absl::StrCat("page_token '", Printable(std::string(token.substr(0, 64))),
                   "' is not one this server gave; pass a next_page_token unchanged, or none for "
                   "the first page"));
}

}  // namespace

absl::StatusOr<int64_t> PageLimit(int64_t limit, int64_t max) {
  if (limit < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "limit = ", limit, " is not accepted; expected 0 (a full page of ", max, ") or more"));
  }
  return limit == 0 || limit > max ? max : limit;
}

std::string TrackPageToken(const storage::TrackCursor& cursor) {
  return absl::StrCat(kTrackPrefix, cursor.time_ns, ".", cursor.row);
}

absl::StatusOr<std::optional<storage::TrackCursor>> ParseTrackPageToken(absl::string_view token) {
  if (token.empty()) return std::nullopt;
  if (token.substr(0, kTrackPrefix.size()) != kTrackPrefix) return NotOurs(token);
  const std::vector<absl::string_view> parts =
      absl::StrSplit(token.substr(kTrackPrefix.size()), '.');
  storage::TrackCursor cursor;
  if (parts.size() != 2 || !absl::SimpleAtoi(parts[0], &cursor.time_ns) ||
      !absl::SimpleAtoi(parts[1], &cursor.row) || cursor.row < 0) {
    return NotOurs(token);
  }
  return cursor;
}

std::string ZonePageToken(const std::string& last_id) {
  return absl::StrCat(kZonePrefix, absl::BytesToHexString(last_id));
}

absl::StatusOr<std::string> ParseZonePageToken(absl::string_view token) {
  if (token.empty()) return std::string();
  if (token.substr(0, kZonePrefix.size()) != kZonePrefix) return NotOurs(token);
  const absl::string_view hex = token.substr(kZonePrefix.size());
  if (hex.empty() || hex.size() % 2 != 0 ||
      hex.find_first_not_of("0123456789abcdef") != absl::string_view::npos) {
    return NotOurs(token);
  }
  return absl::HexStringToBytes(hex);
}

}  // namespace uwb::rpc
