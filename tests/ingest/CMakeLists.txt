# The ingest policy (server/ingest/): batch and per-sample decisions without gRPC, against a
# real store's fleet registry on a temporary SQLite file.
uwb_test(ingest_tests
  SOURCES ingest_policy_test.cc
  LIBS uwb_ingest)
