# The gRPC layer against real servers on loopback and real SQLite files.
add_library(uwb_test_server test_server.cc)
target_link_libraries(uwb_test_server PUBLIC uwb_server uwb_grpc_client GTest::gtest)
uwb_strict(uwb_test_server)

uwb_test(rpc_tests
  SOURCES admin_service_test.cc calibration_service_test.cc ingest_failure_test.cc ingest_service_test.cc positioning_service_test.cc roles_test.cc tls_test.cc restart_test.cc auth_file_test.cc
          listen_address_test.cc server_start_test.cc startup_test.cc server_process.cc
          integrity_support.cc ingest_integrity_test.cc untrusted_input_test.cc stream_lifecycle_test.cc
          ack_regression_test.cc shutdown_test.cc
  LIBS uwb_test_server uwb_sim)
target_compile_definitions(rpc_tests PRIVATE UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>"
                                            UWBCTL_BINARY="$<TARGET_FILE:uwbctl>")
add_dependencies(rpc_tests uwb-server uwbctl)

# Zones end to end: gRPC zone management, a tag walking in and out through the real ingest,
# tracker and zone monitor, roles and refusals.
uwb_test(zone_rpc_tests
  SOURCES zone_service_test.cc
  LIBS uwb_test_server)
