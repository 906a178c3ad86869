# The gRPC layer against real servers on loopback and real SQLite files.
add_library(uwb_test_server test_server.cc)
target_link_libraries(uwb_test_server PUBLIC uwb_server uwb_grpc_client GTest::gtest)
uwb_strict(uwb_test_server)

uwb_test(rpc_tests
  SOURCES admin_service_test.cc calibration_service_test.cc ingest_failure_test.cc ingest_service_test.cc positioning_service_test.cc roles_test.cc tls_test.cc restart_test.cc auth_file_test.cc
          listen_address_test.cc server_start_test.cc startup_test.cc server_process.cc
          integrity_support.cc ingest_integrity_test.cc untrusted_input_test.cc stream_lifecycle_test.cc
          ack_regression_test.cc shutdown_test.cc fleet_service_test.cc
          descriptor_exhaustion_test.cc paging_test.cc protobuf_log_test.cc database_swap_test.cc
  LIBS uwb_test_server uwb_sim PkgConfig::TEST_HTTPLIB)
target_compile_definitions(rpc_tests PRIVATE UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>"
                                            UWBCTL_BINARY="$<TARGET_FILE:uwbctl>"
                                            UWB_PROTO_V1_DIR="${PROJECT_SOURCE_DIR}/proto/uwb/v1")
add_dependencies(rpc_tests uwb-server uwbctl)

# Zones end to end: gRPC zone management, a tag walking in and out through the real ingest,
# tracker and zone monitor, roles and refusals.
uwb_test(zone_rpc_tests
  SOURCES zone_service_test.cc
  LIBS uwb_test_server)

# What broken and hostile clients do to the gRPC edge (tests/rpc/grpc_negative_test.cc): raw
# HTTP/2 frames, lying gRPC prefixes, wrong content types, thousands of streams, deadlines. The
# raw HTTP/2 requests need libnghttp2 (Debian libnghttp2-dev); without it those tests skip.
uwb_test(grpc_negative_tests
  SOURCES grpc_negative_test.cc raw_http2.cc integrity_support.cc
  LIBS uwb_test_server uwb_sim)
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(NGHTTP2 QUIET IMPORTED_TARGET libnghttp2)
endif()
if(NGHTTP2_FOUND)
  target_link_libraries(grpc_negative_tests PRIVATE PkgConfig::NGHTTP2)
  target_compile_definitions(grpc_negative_tests PRIVATE UWB_HAVE_NGHTTP2)
else()
  message(STATUS "libnghttp2 not found: grpc_negative_tests skips its raw HTTP/2 request tests")
endif()
