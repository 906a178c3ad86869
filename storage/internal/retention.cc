#include "storage/internal/retention.h"

#include "server/core/status_macros.h"

namespace uwb::storage::internal {

absl::StatusOr<int64_t> DeleteExpiredSamples(Connection& db, int64_t cutoff_ns, int64_t max_rows) {
  // The time index finds the oldest rows without a scan; the rowid list bounds the work.
  UWB_ASSIGN_OR_RETURN(
      Statement * stmt,
      db.Prepare("DELETE FROM samples WHERE id IN (SELECT id FROM samples WHERE time_ns < ?1 "
                 "ORDER BY time_ns LIMIT ?2)"));
  stmt->Bind(1, cutoff_ns);
  stmt->Bind(2, max_rows);
  UWB_RETURN_IF_ERROR(stmt->Run("delete expired samples"));
  return static_cast<int64_t>(sqlite3_changes(db.get()));
}

}  // namespace uwb::storage::internal
