#include "tests/soak/stored_counts.h"

#include <sqlite3.h>

#include "absl/strings/str_cat.h"

namespace uwb::soak {

StoredCounts ReadDatabase(const std::string& path, const std::vector<std::unique_ptr<Gateway>>& gws,
                          const std::vector<int64_t>& job_ids) {
  StoredCounts c;
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    c.error = absl::StrCat("cannot open ", path, ": ", sqlite3_errmsg(db));
    sqlite3_close(db);
    return c;
  }
  std::map<std::string, std::vector<bool>> acked;
  std::map<std::string, std::vector<int>> seen;
  for (const auto& g : gws) {
    acked[g->id()] = g->acked_seqs();
    seen[g->id()].assign(acked[g->id()].size(), 0);
  }
  sqlite3_stmt* stmt = nullptr;
  const char* samples_sql =
      "SELECT g.id, s.seq FROM samples s LEFT JOIN gateways g ON g.key = s.gateway";
  if (sqlite3_prepare_v2(db, samples_sql, -1, &stmt, nullptr) != SQLITE_OK) {
    c.error = absl::StrCat("reading samples: ", sqlite3_errmsg(db));
  }
  while (stmt != nullptr && sqlite3_step(stmt) == SQLITE_ROW) {
    ++c.rows;
    const unsigned char* gateway = sqlite3_column_text(stmt, 0);
    const int64_t seq = sqlite3_column_int64(stmt, 1);
    auto it = gateway == nullptr ? seen.end() : seen.find(reinterpret_cast<const char*>(gateway));
    if (it == seen.end() || sqlite3_column_type(stmt, 1) == SQLITE_NULL || seq <= 0 ||
        static_cast<size_t>(seq) >= it->second.size()) {
      ++c.foreign;  // a sample no gateway of this run sent
      continue;
    }
    if (++it->second[seq] > 1) ++c.duplicates;
  }
  sqlite3_finalize(stmt);
  for (const auto& [gateway, counts] : seen) {
    const std::vector<bool>& a = acked[gateway];
    for (size_t seq = 1; seq < counts.size(); ++seq) {
      if (a[seq] && counts[seq] == 0) ++c.acked_missing;
      if (!a[seq] && counts[seq] > 0) ++c.not_acked;
    }
  }
  std::map<int64_t, std::string> jobs;
  if (sqlite3_prepare_v2(db, "SELECT id, status FROM calibration_jobs", -1, &stmt, nullptr) !=
      SQLITE_OK) {
    c.error = absl::StrCat("reading jobs: ", sqlite3_errmsg(db));
    stmt = nullptr;
  }
  while (stmt != nullptr && sqlite3_step(stmt) == SQLITE_ROW) {
    const std::string status = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 1));
    jobs[sqlite3_column_int64(stmt, 0)] = status;
    ++c.jobs_by_status[status];
    if (status == "queued" || status == "running")
      c.jobs_not_final.push_back(sqlite3_column_int64(stmt, 0));
  }
  sqlite3_finalize(stmt);
  for (int64_t id : job_ids) c.jobs_missing += jobs.count(id) == 0;
  sqlite3_close(db);
  return c;
}

}  // namespace uwb::soak
