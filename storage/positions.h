// Tag position history: appended by live positioning, read as a tag's track in a time range or
// as the latest fix per tag for dashboards. Appends are group-committed by the writer thread
// together with ingest; reads use pooled reader connections. Thread-safe.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/core/position_fix.h"

namespace uwb::storage {

namespace internal {
struct StoreContext;
}

// Where a page of a track ended: its last fix's time and row (fixes of one time keep their row
// order, so no page boundary splits or repeats them).
struct TrackCursor {
  int64_t time_ns = 0;
  int64_t row = 0;
};

struct TrackPage {
  std::vector<PositionFix> fixes;
  std::optional<TrackCursor> next;  // set when more fixes follow in the range
};

class PositionStore {
 public:
  explicit PositionStore(internal::StoreContext* context) : context_(context) {}

  // Appends in one transaction; returns after the commit. INVALID_ARGUMENT (nothing stored) for
  // an empty tag or non-finite coordinates.
  absl::Status Append(const std::vector<PositionFix>& fixes);

  // Fixes of `tag` with from_ns <= time_ns < to_ns in time order, at most `limit` (<= 0: all).
  absl::StatusOr<std::vector<PositionFix>> Track(
      const std::string& tag, int64_t from_ns = std::numeric_limits<int64_t>::min(),
      int64_t to_ns = std::numeric_limits<int64_t>::max(), int64_t limit = 0);
  // One page of the same: at most `limit` (>= 1) fixes after `after` (none: from the start).
  // What requests from outside read, so that no answer grows with the history.
  absl::StatusOr<TrackPage> ReadTrackPage(const std::string& tag, int64_t from_ns, int64_t to_ns,
                                          int64_t limit, std::optional<TrackCursor> after);
  // NOT_FOUND when the tag has no fix.
  absl::StatusOr<PositionFix> Latest(const std::string& tag);
  // The newest fix of every tag, by tag id.
  absl::StatusOr<std::vector<PositionFix>> LatestAll();

 private:
  internal::StoreContext* context_;
};

}  // namespace uwb::storage
