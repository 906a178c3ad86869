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
  // NOT_FOUND when the tag has no fix.
  absl::StatusOr<PositionFix> Latest(const std::string& tag);
  // The newest fix of every tag, by tag id.
  absl::StatusOr<std::vector<PositionFix>> LatestAll();

 private:
  internal::StoreContext* context_;
};

}  // namespace uwb::storage
