# The command-line tools end to end: the real uwb-sim, uwbctl and uwb-server binaries, the server
# a child on loopback with a temporary SQLite file.
uwb_test(cli_tests
  SOURCES ingest_cli_test.cc uwbctl_cli_test.cc tools_cli_test.cc zones_cli_test.cc cli_process.cc
  LIBS uwb_core uwb_grpc_client)
target_include_directories(cli_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(cli_tests PRIVATE
  UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>"
  UWBCTL_BINARY="$<TARGET_FILE:uwbctl>"
  UWB_SIM_BINARY="$<TARGET_FILE:uwb-sim>"
  README_PATH="${PROJECT_SOURCE_DIR}/README.md")
add_dependencies(cli_tests uwb-server uwbctl uwb-sim)
