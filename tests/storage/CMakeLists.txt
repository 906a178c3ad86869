# Tests of the SQLite store (storage/): real database files in temporary folders, one source a
# unit, plus the crash-consistency test (forks a writer and SIGKILLs it).
uwb_test(storage_tests
  SOURCES backup_test.cc calibrations_test.cc crash_test.cc db_file_test.cc fleet_test.cc
          positions_test.cc retention_test.cc sample_insert_test.cc samples_test.cc schema_test.cc
          store_test.cc zones_test.cc
  LIBS uwb_storage absl::strings absl::time)

# Ingest and calibration-read throughput against bare SQLite loops in the same run (a program
# that prints ratios; not run by CTest).
add_executable(storage_bench storage_bench.cc)
target_link_libraries(storage_bench PRIVATE uwb_storage uwb_sim)
uwb_strict(storage_bench)

# Seq-less against seq'd ingest of the same samples, per million up to 10 M (a program that
# prints ratios; not run by CTest).
add_executable(seqless_bench seqless_bench.cc)
target_link_libraries(seqless_bench PRIVATE uwb_storage uwb_sim)
uwb_strict(seqless_bench)
