# The SQLite store: schema and migrations, the single batched writer, pooled readers, the
# fleet registry, sample scans for calibration, calibration jobs and results, positions and
# retention. Depends on the pure core for the sample type and the ADS-TWR estimator only.
add_library(uwb_storage
  calibrations.cc
  fleet.cc
  positions.cc
  samples.cc
  store.cc
  zones.cc
  internal/backup.cc
  internal/db_file.cc
  internal/reader_pool.cc
  internal/retention.cc
  internal/sample_insert.cc
  internal/sample_key.cc
  internal/schema.cc
  internal/sqlite.cc
  internal/writer.cc
)
target_include_directories(uwb_storage PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_storage
  PUBLIC uwb_core uwb_calibration_model uwb_zones_core SQLite::SQLite3 absl::status absl::statusor absl::strings absl::str_format
         absl::flat_hash_map absl::flat_hash_set absl::span absl::time
         Threads::Threads)
uwb_strict(uwb_storage)
