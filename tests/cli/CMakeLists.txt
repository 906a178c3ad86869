# The command-line tools end to end: the real uwb-sim and uwbctl binaries against a real
# uwb-server child on loopback with a temporary SQLite file.
uwb_test(cli_tests
  SOURCES ingest_cli_test.cc cli_process.cc zones_cli_test.cc
  LIBS uwb_core)
target_include_directories(cli_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(cli_tests PRIVATE
  UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>"
  UWBCTL_BINARY="$<TARGET_FILE:uwbctl>"
  UWB_SIM_BINARY="$<TARGET_FILE:uwb-sim>")
add_dependencies(cli_tests uwb-server uwbctl uwb-sim)
