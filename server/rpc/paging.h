// Pages of the read routes whose answers would otherwise grow with the data (a track, the
// zones): a limit coerced to the route's maximum, and the page tokens, opaque to clients, that
// say where the next page starts. A token that is not one this server gave is INVALID_ARGUMENT
// naming it. Pure functions.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "storage/positions.h"

namespace uwb::rpc {

inline constexpr int64_t kMaxTrackPage = 10000;  // fixes, about 2 MB of protobuf
inline constexpr int64_t kMaxZonePage = 100;     // zones, at most 100 000 vertices

// The page size for a request's `limit`: 0 or more than `max` -> `max`; negative refused.
absl::StatusOr<int64_t> PageLimit(int64_t limit, int64_t max);

std::string TrackPageToken(const storage::TrackCursor& cursor);
// Empty -> nullopt (the first page).
absl::StatusOr<std::optional<storage::TrackCursor>> ParseTrackPageToken(absl::string_view token);

std::string ZonePageToken(const std::string& last_id);
// The last zone id of the previous page; empty -> "" (the first page).
absl::StatusOr<std::string> ParseZonePageToken(absl::string_view token);

}  // namespace uwb::rpc
