#include "server/rpc/paging.h"

#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "server/core/printable.h"
#include "server/core/status_macros.h"

namespace uwb::rpc {
namespace {

// "<kind>1.": a later format would be "<kind>2.".
std::string PrefixOf(PageKind kind) {
  return absl::StrCat(std::string(1, static_cast<char>(kind)), "1.");
}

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

std::string IdPageToken(PageKind kind, const std::string& last_id) {
  return absl::StrCat(PrefixOf(kind), absl::BytesToHexString(last_id));
}

absl::StatusOr<std::string> ParseIdPageToken(PageKind kind, absl::string_view token) {
  if (token.empty()) return std::string();
  const std::string prefix = PrefixOf(kind);
  if (token.substr(0, prefix.size()) != prefix) return NotOurs(token);
  const absl::string_view hex = token.substr(prefix.size());
  if (hex.empty() || hex.size() % 2 != 0 ||
      hex.find_first_not_of("0123456789abcdef") != absl::string_view::npos) {
    return NotOurs(token);
  }
  return absl::HexStringToBytes(hex);
}

std::string PairPageToken(PageKind kind, int64_t a, int64_t b) {
  return absl::StrCat(PrefixOf(kind), a, ".", b);
}

absl::StatusOr<std::optional<std::pair<int64_t, int64_t>>> ParsePairPageToken(
    PageKind kind, absl::string_view token) {
  if (token.empty()) return std::nullopt;
  const std::string prefix = PrefixOf(kind);
  if (token.substr(0, prefix.size()) != prefix) return NotOurs(token);
  const std::vector<absl::string_view> parts = absl::StrSplit(token.substr(prefix.size()), '.');
  std::pair<int64_t, int64_t> cursor;
  if (parts.size() != 2 || !absl::SimpleAtoi(parts[0], &cursor.first) ||
      !absl::SimpleAtoi(parts[1], &cursor.second) || cursor.second < 0) {
    return NotOurs(token);
  }
  return cursor;
}

std::string TrackPageToken(const storage::TrackCursor& cursor) {
  return PairPageToken(PageKind::kTrack, cursor.time_ns, cursor.row);
}

absl::StatusOr<std::optional<storage::TrackCursor>> ParseTrackPageToken(absl::string_view token) {
  UWB_ASSIGN_OR_RETURN(auto pair, ParsePairPageToken(PageKind::kTrack, token));
  if (!pair) return std::nullopt;
  return storage::TrackCursor{pair->first, pair->second};
}

std::string ZonePageToken(const std::string& last_id) {
  return IdPageToken(PageKind::kZones, last_id);
}

absl::StatusOr<std::string> ParseZonePageToken(absl::string_view token) {
  return ParseIdPageToken(PageKind::kZones, token);
}

}  // namespace uwb::rpc
