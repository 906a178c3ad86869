# The soak / chaos program: the real uwb-server binary under load, SIGKILLs and a full disk
# (see tests/soak/run.sh and README "Soak and chaos"). Not a unit test: run.sh runs it.
pkg_check_modules(SOAK_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_executable(soak soak_main.cc server_supervisor.cc disk_chaos.cc workload.cc)
target_link_libraries(soak PRIVATE uwb_sim uwb_grpc_client uwb_proto SQLite::SQLite3
  PkgConfig::SOAK_HTTPLIB absl::strings absl::str_format)
target_compile_definitions(soak PRIVATE UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>")
uwb_strict(soak)
add_dependencies(soak uwb-server)
set_property(GLOBAL APPEND PROPERTY UWB_TEST_PROGRAMS soak)

# A short run (about 25 s: two kills and a full disk) so that the suite catches what breaks it;
# CI runs the full one with tests/soak/run.sh.
add_test(NAME soak.short
  COMMAND soak --seconds 20 --seed 7 --kill-every 4:7 --disk-full-every 5:8)
set_tests_properties(soak.short PROPERTIES TIMEOUT 180)
