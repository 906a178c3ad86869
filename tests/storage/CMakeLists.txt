# Tests of the SQLite store (storage/): real database files in temporary folders, one source a
# unit, plus the crash-consistency test (forks a writer and SIGKILLs it).
uwb_test(storage_tests
  SOURCES calibrations_test.cc crash_test.cc fleet_test.cc positions_test.cc retention_test.cc
          samples_test.cc schema_test.cc store_test.cc
  LIBS uwb_storage absl::synchronization absl::strings)
