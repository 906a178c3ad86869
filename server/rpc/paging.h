// Pages of the read routes whose answers would otherwise grow with the data (a track, the
// zones): a limit coerced to the route's maximum, and the page tokens, opaque to clients, that
// say where the next page starts. A token that is not one this server gave is INVALID_ARGUMENT
// naming it. Pure functions.
#pragma once

#include <algorithm>
#include <cstdint>
#include <iterator>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "storage/positions.h"

namespace uwb::rpc {

inline constexpr int64_t kMaxTrackPage = 10000;  // fixes, about 2 MB of protobuf
inline constexpr int64_t kMaxZonePage = 100;     // zones, and at most:
// vertices in a page of zones (the zone that crosses it ends the page; a page holds at least one
// zone): 100 zones of the maximum 1000 vertices were a 3.3 MB reply that took 24 MB to build.
inline constexpr int64_t kMaxZonePageVertices = 20000;

inline constexpr int64_t kMaxDevicePage = 1000;      // devices, and gateways
inline constexpr int64_t kMaxLatestPage = 10000;     // tags' newest fixes
inline constexpr int64_t kMaxZoneEventPage = 10000;  // zone events
inline constexpr int64_t kMaxJobPage = 100;          // calibration jobs (each with its request)

// What a page token pages through; its letter starts the token, so that a token of one list
// given to another (or one of a later format) is refused rather than misread.
enum class PageKind : char {
  kTrack = 't',
  kZones = 'z',
  kDevices = 'd',
  kGateways = 'g',
  kLatest = 'p',
  kZoneEvents = 'e',
  kJobs = 'j',
};

// A list ordered by a text id (zones, devices, gateways, tags): the last id of the page.
std::string IdPageToken(PageKind kind, const std::string& last_id);
// Empty -> "" (the first page).
absl::StatusOr<std::string> ParseIdPageToken(PageKind kind, absl::string_view token);

// A list ordered by two integers (a track's time and row, zone events' time and id) or by one
// (jobs' id, with b = 0): the last item's.
std::string PairPageToken(PageKind kind, int64_t a, int64_t b);
// Empty -> nullopt (the first page).
absl::StatusOr<std::optional<std::pair<int64_t, int64_t>>> ParsePairPageToken(
    PageKind kind, absl::string_view token);

// The page size for a request's `limit`: 0 or more than `max` -> `max`; negative refused.
absl::StatusOr<int64_t> PageLimit(int64_t limit, int64_t max);

// One page of a list held whole (devices, gateways, tags' newest fixes): the items after the
// token's id in id order, at most `limit` (coerced to `max`), and in `next_token` the token of
// the next page ("" after the last).
template <class T, class IdOf>
absl::StatusOr<std::vector<T>> PageById(std::vector<T> items, IdOf id_of, PageKind kind,
                                        absl::string_view token, int64_t limit, int64_t max,
                                        std::string* next_token) {
  absl::StatusOr<std::string> after = ParseIdPageToken(kind, token);
  if (!after.ok()) return after.status();
  absl::StatusOr<int64_t> size = PageLimit(limit, max);
  if (!size.ok()) return size.status();
  std::sort(items.begin(), items.end(),
            [&](const T& a, const T& b) { return id_of(a) < id_of(b); });
  auto first = items.begin();
  if (!token.empty()) {
    first =
        std::upper_bound(items.begin(), items.end(), *after,
                         [&](const std::string& id, const T& item) { return id < id_of(item); });
  }
  const auto left = std::distance(first, items.end());
  const auto last = first + std::min<int64_t>(left, *size);
  next_token->clear();
  if (last != items.end()) *next_token = IdPageToken(kind, id_of(*(last - 1)));
  return std::vector<T>(std::make_move_iterator(first), std::make_move_iterator(last));
}

std::string TrackPageToken(const storage::TrackCursor& cursor);
// Empty -> nullopt (the first page).
absl::StatusOr<std::optional<storage::TrackCursor>> ParseTrackPageToken(absl::string_view token);

std::string ZonePageToken(const std::string& last_id);
// The last zone id of the previous page; empty -> "" (the first page).
absl::StatusOr<std::string> ParseZonePageToken(absl::string_view token);

}  // namespace uwb::rpc
