#include "storage/internal/schema.h"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <vector>

#include "absl/strings/str_cat.h"
#include "server/core/ds_twr.h"
#include "server/core/status_macros.h"
#include "storage/internal/sample_key.h"

namespace uwb::storage::internal {
namespace {

// Version 1. Rows refer to devices and gateways by interned integer keys, which keeps a sample
// row at ~60 bytes and lets readers filter on integers. Device keys are never deleted (history
// refers to them); the registry (`devices`) is separate so that deleting a device keeps its
// samples readable.
constexpr char kSchemaV1[] = R"sql(
CREATE TABLE device_keys (
  key INTEGER PRIMARY KEY,
  id TEXT NOT NULL UNIQUE
);
CREATE TABLE devices (
  key INTEGER PRIMARY KEY REFERENCES device_keys(key),
  role TEXT NOT NULL CHECK (role IN ('anchor', 'tag')),
  x_m REAL, y_m REAL, z_m REAL,
  antenna_delay_ticks REAL,
  created_ns INTEGER NOT NULL,
  updated_ns INTEGER NOT NULL,
  CHECK ((x_m IS NULL) = (y_m IS NULL) AND (y_m IS NULL) = (z_m IS NULL))
);
CREATE TABLE device_metadata (
  device_key INTEGER NOT NULL REFERENCES devices(key) ON DELETE CASCADE,
  name TEXT NOT NULL,
  value TEXT NOT NULL,
  PRIMARY KEY (device_key, name)
) WITHOUT ROWID;
CREATE TABLE gateways (
  key INTEGER PRIMARY KEY,
  id TEXT NOT NULL UNIQUE,
  description TEXT NOT NULL DEFAULT '',
  created_ns INTEGER NOT NULL,
  last_seen_ns INTEGER
);
-- No foreign keys on samples: the writer interns keys itself, and FK checks would cost a
-- lookup per inserted row.
CREATE TABLE samples (
  id INTEGER PRIMARY KEY,
  gateway INTEGER NOT NULL,
  seq INTEGER,
  initiator INTEGER NOT NULL,
  responder INTEGER NOT NULL,
  time_ns INTEGER NOT NULL,
  poll_tx INTEGER NOT NULL,
  poll_rx INTEGER NOT NULL,
  resp_tx INTEGER NOT NULL,
  resp_rx INTEGER NOT NULL,
  final_tx INTEGER NOT NULL,
  final_rx INTEGER NOT NULL,
  rx_power_dbm REAL
);
-- Idempotent ingest. NULL seqs are distinct in a UNIQUE index, so seq-less samples never clash.
CREATE UNIQUE INDEX samples_gateway_seq ON samples (gateway, seq);
-- Calibration windows and retention.
CREATE INDEX samples_time ON samples (time_ns);
CREATE TABLE calibration_jobs (
  id INTEGER PRIMARY KEY,
  method TEXT NOT NULL,
  parameters TEXT NOT NULL,
  status TEXT NOT NULL
    CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
  progress REAL NOT NULL DEFAULT 0,
  error TEXT NOT NULL DEFAULT '',
  created_ns INTEGER NOT NULL,
  started_ns INTEGER,
  finished_ns INTEGER
);
CREATE TABLE calibration_delays (
  job_id INTEGER NOT NULL REFERENCES calibration_jobs(id) ON DELETE CASCADE,
  device TEXT NOT NULL,
  delay_ticks REAL NOT NULL,
  std_error_ticks REAL NOT NULL,
  PRIMARY KEY (job_id, device)
) WITHOUT ROWID;
CREATE TABLE calibration_pairs (
  job_id INTEGER NOT NULL REFERENCES calibration_jobs(id) ON DELETE CASCADE,
  initiator TEXT NOT NULL,
  responder TEXT NOT NULL,
  reference_distance_m REAL NOT NULL,
  samples INTEGER NOT NULL,
  mean_error_before_m REAL NOT NULL,
  mean_error_after_m REAL NOT NULL,
  std_m REAL NOT NULL,
  PRIMARY KEY (job_id, initiator, responder)
) WITHOUT ROWID;
CREATE TABLE active_calibration (
  singleton INTEGER PRIMARY KEY CHECK (singleton = 1),
  job_id INTEGER NOT NULL REFERENCES calibration_jobs(id),
  activated_ns INTEGER NOT NULL
);
CREATE TABLE positions (
  id INTEGER PRIMARY KEY,
  tag INTEGER NOT NULL REFERENCES device_keys(key),
  time_ns INTEGER NOT NULL,
  x_m REAL NOT NULL, y_m REAL NOT NULL, z_m REAL NOT NULL,
  anchors_used INTEGER NOT NULL,
  residual_rms_m REAL,  -- NULL when unknown
  dop REAL,
  calibration_id INTEGER
);
CREATE INDEX positions_tag_time ON positions (tag, time_ns);
)sql";

// Version 2: the raw ADS-TWR ToF per sample, so a calibration scan reads one REAL instead of
// six timestamps and redoing the arithmetic; back-filled for the rows already stored. And the
// observability verdict of each solved delay.
constexpr char kSchemaV2[] = R"sql(
ALTER TABLE samples ADD COLUMN ads_tof_ticks REAL;
UPDATE samples SET ads_tof_ticks =
  uwb_ads_tof_ticks(poll_tx, poll_rx, resp_tx, resp_rx, final_tx, final_rx);
ALTER TABLE calibration_delays ADD COLUMN resolved INTEGER NOT NULL DEFAULT 1;
)sql";

// Version 3: methods without a standard error (none, rough) store NULL there. SQLite cannot drop
// a NOT NULL constraint in place, so the table is rebuilt with its rows.
constexpr char kSchemaV3[] = R"sql(
CREATE TABLE calibration_delays_v3 (
  job_id INTEGER NOT NULL REFERENCES calibration_jobs(id) ON DELETE CASCADE,
  device TEXT NOT NULL,
  delay_ticks REAL NOT NULL,
  std_error_ticks REAL,  -- NULL when the method has none
  resolved INTEGER NOT NULL DEFAULT 1,
  PRIMARY KEY (job_id, device)
) WITHOUT ROWID;
INSERT INTO calibration_delays_v3 (job_id, device, delay_ticks, std_error_ticks, resolved)
  SELECT job_id, device, delay_ticks, std_error_ticks, resolved FROM calibration_delays;
DROP TABLE calibration_delays;
ALTER TABLE calibration_delays_v3 RENAME TO calibration_delays;
)sql";

// Version 4: a duplicate is the same exchange resent, not merely the same number. The unique key
// becomes (gateway, seq, content hash), so a gateway whose seq restarted (a reboot, a second log
// under its name) is stored instead of being counted as "already stored". Seqs the server used
// to derive for seq-less samples (a random hash: slow, scattered inserts) and the store's NULL
// seqs become the append-friendly DerivedSeq; the old index goes first so that rewriting them
// cannot clash. `store_probe` is a one-row table the server writes to find out whether the
// database has become writable again after failed commits.
constexpr char kSchemaV4[] = R"sql(
DROP INDEX samples_gateway_seq;
ALTER TABLE samples ADD COLUMN content_hash INTEGER NOT NULL DEFAULT 0;
UPDATE samples SET content_hash =
  uwb_content_hash(initiator, responder, poll_tx, poll_rx, resp_tx, resp_rx, final_tx, final_rx);
UPDATE samples SET seq = uwb_derived_seq(time_ns, poll_tx)
  WHERE seq IS NULL OR seq >= 4611686018427387904;
CREATE UNIQUE INDEX samples_dedupe ON samples (gateway, seq, content_hash);
CREATE TABLE store_probe (
  singleton INTEGER PRIMARY KEY CHECK (singleton = 1),
  written_ns INTEGER NOT NULL,
  pad BLOB  -- written and cleared by each probe, so that it needs new pages as a batch would
);
)sql";

// Version 5: a succeeded job's quality verdict (good | suspect | bad, '' = not assessed, as for
// every job stored before) and its reasons, one per line; activation refuses a bad one.
constexpr char kSchemaV5[] = R"sql(
ALTER TABLE calibration_jobs ADD COLUMN verdict TEXT NOT NULL DEFAULT '';
ALTER TABLE calibration_jobs ADD COLUMN verdict_reasons TEXT NOT NULL DEFAULT '';
)sql";

// Version 6: what a position fix's checks said. NULL on fixes stored before: their quality is
// unknown, not good.
constexpr char kSchemaV6[] = R"sql(
ALTER TABLE positions ADD COLUMN quality TEXT;
ALTER TABLE positions ADD COLUMN excluded_anchors TEXT;
ALTER TABLE positions ADD COLUMN quality_reasons TEXT;
ALTER TABLE positions ADD COLUMN horizontal_sigma_m REAL;
ALTER TABLE positions ADD COLUMN vertical_sigma_m REAL;
)sql";

// Version 7: zones (geofencing). A zone is a polygon (its vertices in order) with an optional
// height band, named by the operator. Events keep the zone's and tag's names as text, not keys:
// they are history and outlive a deleted zone. `zone_occupancy` is who is in which zone now,
// maintained with the events in one transaction, so a restart resumes without entering everyone
// again; it goes with its zone.
constexpr char kSchemaV7[] = R"sql(
CREATE TABLE zones (
  key INTEGER PRIMARY KEY,
  id TEXT NOT NULL UNIQUE,
  z_min_m REAL,
  z_max_m REAL,
  created_ns INTEGER NOT NULL,
  CHECK ((z_min_m IS NULL) = (z_max_m IS NULL))
);
CREATE TABLE zone_vertices (
  zone_key INTEGER NOT NULL REFERENCES zones(key) ON DELETE CASCADE,
  idx INTEGER NOT NULL,
  x_m REAL NOT NULL,
  y_m REAL NOT NULL,
  PRIMARY KEY (zone_key, idx)
) WITHOUT ROWID;
CREATE TABLE zone_events (
  id INTEGER PRIMARY KEY,
  zone TEXT NOT NULL,
  tag TEXT NOT NULL,
  kind TEXT NOT NULL CHECK (kind IN ('enter', 'exit')),
  time_ns INTEGER NOT NULL,
  confirmed_ns INTEGER NOT NULL,
  x_m REAL NOT NULL, y_m REAL NOT NULL, z_m REAL NOT NULL
);
CREATE INDEX zone_events_time ON zone_events (time_ns);
CREATE INDEX zone_events_tag_time ON zone_events (tag, time_ns);
CREATE TABLE zone_occupancy (
  zone_key INTEGER NOT NULL REFERENCES zones(key) ON DELETE CASCADE,
  tag TEXT NOT NULL,
  since_ns INTEGER NOT NULL,
  PRIMARY KEY (zone_key, tag)
) WITHOUT ROWID;
)sql";

// Version 8: the tracking filter's estimate beside a fix (TrackedPosition); NULL for
// fixes without one (filter off, track not started, or stored before). tracked_state is
// 'updated', 'restarted' or 'predicted'.
constexpr char kSchemaV8[] = R"sql(
ALTER TABLE positions ADD COLUMN tracked_state TEXT
  CHECK (tracked_state IN ('updated', 'restarted', 'predicted'));
ALTER TABLE positions ADD COLUMN tracked_x_m REAL;
ALTER TABLE positions ADD COLUMN tracked_y_m REAL;
ALTER TABLE positions ADD COLUMN tracked_z_m REAL;
ALTER TABLE positions ADD COLUMN tracked_vx_mps REAL;
ALTER TABLE positions ADD COLUMN tracked_vy_mps REAL;
ALTER TABLE positions ADD COLUMN tracked_vz_mps REAL;
ALTER TABLE positions ADD COLUMN tracked_horizontal_sigma_m REAL;
ALTER TABLE positions ADD COLUMN tracked_vertical_sigma_m REAL;
ALTER TABLE positions ADD COLUMN tracked_ranges_used INTEGER;
ALTER TABLE positions ADD COLUMN tracked_gated_anchors TEXT;
)sql";

// Version 9: the whole calibration result (calibration::CalibrationResult): sample counts,
// iterations and the speed of light with the job, each pair's robust statistics (median error
// and 1.4826 MAD, NULL for jobs stored before), and the pairs left out with their reason.
// calibration_delays.resolved is no longer written (it was always 1: a job whose pair graph
// leaves a device unresolved fails).
constexpr char kSchemaV9[] = R"sql(
ALTER TABLE calibration_jobs ADD COLUMN samples_used INTEGER NOT NULL DEFAULT 0;
ALTER TABLE calibration_jobs ADD COLUMN invalid_samples INTEGER NOT NULL DEFAULT 0;
ALTER TABLE calibration_jobs ADD COLUMN unreferenced_samples INTEGER NOT NULL DEFAULT 0;
ALTER TABLE calibration_jobs ADD COLUMN iterations INTEGER NOT NULL DEFAULT 0;
ALTER TABLE calibration_jobs ADD COLUMN speed_of_light_mps REAL NOT NULL DEFAULT 0;
ALTER TABLE calibration_pairs ADD COLUMN median_error_after_m REAL;
ALTER TABLE calibration_pairs ADD COLUMN robust_std_after_m REAL;
CREATE TABLE calibration_excluded_pairs (
  job_id INTEGER NOT NULL REFERENCES calibration_jobs(id) ON DELETE CASCADE,
  initiator TEXT NOT NULL,
  responder TEXT NOT NULL,
  samples INTEGER NOT NULL,
  reason TEXT NOT NULL,
  PRIMARY KEY (job_id, initiator, responder)
) WITHOUT ROWID;
)sql";

const std::vector<const char*>& Migrations() {
  static const std::vector<const char*> migrations = {kSchemaV1, kSchemaV2, kSchemaV3,
                                                      kSchemaV4, kSchemaV5, kSchemaV6,
                                                      kSchemaV7, kSchemaV8, kSchemaV9};
  return migrations;
}

void AdsTofFunction(sqlite3_context* context, int argc, sqlite3_value** argv) {
  if (argc != 6) {
    sqlite3_result_error(context, "uwb_ads_tof_ticks takes 6 timestamps", -1);
    return;
  }
  DsTwrTimestamps t;
  uint64_t* fields[] = {&t.poll_tx, &t.poll_rx, &t.resp_tx, &t.resp_rx, &t.final_tx, &t.final_rx};
  for (int k = 0; k < 6; ++k) {
    *fields[k] = static_cast<uint64_t>(sqlite3_value_int64(argv[k]));
  }
  sqlite3_result_double(context, AdsTofTicks(ComputeIntervals(t)));
}

void ContentHashFunction(sqlite3_context* context, int argc, sqlite3_value** argv) {
  if (argc != 8) {
    sqlite3_result_error(context, "uwb_content_hash takes 2 keys and 6 timestamps", -1);
    return;
  }
  DsTwrTimestamps t;
  uint64_t* fields[] = {&t.poll_tx, &t.poll_rx, &t.resp_tx, &t.resp_rx, &t.final_tx, &t.final_rx};
  for (int k = 0; k < 6; ++k) {
    *fields[k] = static_cast<uint64_t>(sqlite3_value_int64(argv[k + 2]));
  }
  sqlite3_result_int64(context, ContentHash(static_cast<int32_t>(sqlite3_value_int64(argv[0])),
                                            static_cast<int32_t>(sqlite3_value_int64(argv[1])), t));
}

void DerivedSeqFunction(sqlite3_context* context, int argc, sqlite3_value** argv) {
  if (argc != 2) {
    sqlite3_result_error(context, "uwb_derived_seq takes time_ns and poll_tx", -1);
    return;
  }
  sqlite3_result_int64(context, DerivedSeq(sqlite3_value_int64(argv[0]),
                                           static_cast<uint64_t>(sqlite3_value_int64(argv[1]))));
}

absl::Status NewerSchemaError(const std::string& path, int64_t version) {
  return absl::FailedPreconditionError(absl::StrCat(
      "database '", path, "' has schema version ", version, ", newer than this binary supports (",
      kSchemaVersion, "); it was not modified. Run a newer server or restore an older copy."));
}

}  // namespace

absl::Status RegisterFunctions(Connection& db) {
  const struct {
    const char* name;
    int args;
    void (*function)(sqlite3_context*, int, sqlite3_value**);
  } functions[] = {{"uwb_ads_tof_ticks", 6, &AdsTofFunction},
                   {"uwb_content_hash", 8, &ContentHashFunction},
                   {"uwb_derived_seq", 2, &DerivedSeqFunction}};
  for (const auto& f : functions) {
    const int rc =
        sqlite3_create_function(db.get(), f.name, f.args, SQLITE_UTF8 | SQLITE_DETERMINISTIC,
                                nullptr, f.function, nullptr, nullptr);
    if (rc != SQLITE_OK) return SqliteStatus(db.get(), rc, absl::StrCat("register ", f.name));
  }
  return absl::OkStatus();
}

absl::Status InspectExistingFile(const std::string& path) {
  std::error_code error;
  if (!std::filesystem::exists(path, error)) return absl::OkStatus();
  if (!std::filesystem::is_regular_file(path, error)) {
    return absl::FailedPreconditionError(
        absl::StrCat("database path '", path, "' exists but is not a regular file"));
  }
  const uintmax_t size = std::filesystem::file_size(path, error);
  if (error) {
    return absl::UnavailableError(
        absl::StrCat("cannot stat database '", path, "': ", error.message()));
  }
  if (size == 0) return absl::OkStatus();  // SQLite treats an empty file as a new database

  // The header check comes first so that SQLite never opens a foreign file at all.
  constexpr char kMagic[] = "SQLite format 3";  // 16 bytes with the NUL
  char header[16] = {};
  std::ifstream in(path, std::ios::binary);
  in.read(header, sizeof(header));
  if (!in || std::memcmp(header, kMagic, sizeof(header)) != 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("'", path, "' is not an SQLite database (", size,
                     " bytes, no SQLite header); refusing to open it. Expected a uwb store "
                     "or a path that does not exist yet."));
  }

  UWB_ASSIGN_OR_RETURN(std::unique_ptr<Connection> db,
                       Connection::Open(path, SQLITE_OPEN_READONLY, 2000));
  auto annotate = [&](const absl::Status& status) {
    return absl::Status(status.code(), absl::StrCat("database '", path, "' cannot be read (",
                                                    status.message(), "); it was not modified"));
  };
  absl::StatusOr<int64_t> application_id = db->QueryInt("PRAGMA application_id");
  if (!application_id.ok()) return annotate(application_id.status());
  absl::StatusOr<int64_t> version = db->QueryInt("PRAGMA user_version");
  if (!version.ok()) return annotate(version.status());
  // Reading the schema parses every table definition: catches most corrupted first pages.
  absl::StatusOr<int64_t> objects = db->QueryInt("SELECT count(*) FROM sqlite_schema");
  if (!objects.ok()) return annotate(objects.status());

  if (*application_id == kApplicationId) {
    if (*version > kSchemaVersion) return NewerSchemaError(path, *version);
    return absl::OkStatus();
  }
  if (*application_id == 0 && *version == 0 && *objects == 0) return absl::OkStatus();
  return absl::FailedPreconditionError(absl::StrCat(
      "'", path, "' is an SQLite database of another application (application_id ", *application_id,
      ", user_version ", *version, ", ", *objects, " schema objects); refusing to modify it"));
}

absl::Status Migrate(Connection& db, int target_version) {
  if (target_version < 1 || target_version > kSchemaVersion) {
    return absl::InvalidArgumentError(absl::StrCat("target schema version ", target_version,
                                                   " is not in [1, ", kSchemaVersion, "]"));
  }
  UWB_RETURN_IF_ERROR(RegisterFunctions(db));
  for (;;) {
    // IMMEDIATE: two processes opening the same new file must not both create the schema.
    UWB_RETURN_IF_ERROR(db.Exec("BEGIN IMMEDIATE"));
    absl::StatusOr<int64_t> version = db.QueryInt("PRAGMA user_version");
    absl::Status status = version.status();
    if (status.ok() && *version > kSchemaVersion) status = NewerSchemaError(db.path(), *version);
    if (status.ok() && *version >= target_version) {
      return db.Exec("COMMIT");
    }
    if (status.ok()) {
      const int next = static_cast<int>(*version) + 1;
      status = db.Exec(Migrations()[static_cast<size_t>(next - 1)]);
      if (status.ok()) {
        status = db.Exec(absl::StrCat("PRAGMA application_id = ", kApplicationId,
                                      "; PRAGMA user_version = ", next));
      }
      if (!status.ok()) {
        status = absl::Status(status.code(), absl::StrCat("migration to schema version ", next,
                                                          " failed: ", status.message()));
      }
    }
    if (status.ok()) status = db.Exec("COMMIT");
    if (!status.ok()) {
      db.Exec("ROLLBACK").IgnoreError();
      return status;
    }
  }
}

}  // namespace uwb::storage::internal
