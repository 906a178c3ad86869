# The soak / chaos program: the real uwb-server binary under load, SIGKILLs and a full disk
# (see tests/soak/run.sh and README "Soak and chaos"). Not a unit test: run.sh runs it. Its parts
# (the supervised server, the honest clients, the database check) serve the hostile program too.
add_library(uwb_soak_parts server_supervisor.cc disk_chaos.cc workload.cc stored_counts.cc)
target_link_libraries(uwb_soak_parts PUBLIC uwb_sim uwb_grpc_client uwb_proto SQLite::SQLite3
  PkgConfig::TEST_HTTPLIB absl::strings absl::str_format)
uwb_strict(uwb_soak_parts)

add_executable(soak soak_main.cc)
target_link_libraries(soak PRIVATE uwb_soak_parts)
target_compile_definitions(soak PRIVATE UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>")
uwb_strict(soak)
add_dependencies(soak uwb-server)
set_property(GLOBAL APPEND PROPERTY UWB_TEST_PROGRAMS soak)
# A short run (about 25 s: two kills and a full disk) so that the suite catches what breaks it;
# CI runs the full one with tests/soak/run.sh.
add_test(NAME soak.short
  COMMAND soak --seconds 20 --seed 7 --kill-every 4:7 --disk-full-every 5:8)
set_tests_properties(soak.short PROPERTIES TIMEOUT 180)
