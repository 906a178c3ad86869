include(GoogleTest)

# The tests' HTTP client: an independent library (Debian's cpp-httplib), not the server's own
# Boost.Beast listener, talks to the server.
find_package(PkgConfig REQUIRED)
pkg_check_modules(TEST_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

# tests/data/ds_twr_exchanges.csv is a copy of ../shared/vectors/ (reference exchanges from an
# independent simulator), kept here so that a clone tests on its own.

# uwb_test(NAME SOURCES... LIBS ...): one test binary per module, registered with CTest; each
# source file holds the tests of one unit.
function(uwb_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gmock GTest::gtest_main)
  uwb_strict(${name})
  # A test that hangs fails after 5 minutes instead of holding the run (the longest takes ~25 s,
  # under TSan).
  gtest_discover_tests(${name} TEST_PREFIX "${name}." DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 300)
  set_property(GLOBAL APPEND PROPERTY UWB_TEST_PROGRAMS ${name})
endfunction()

uwb_test(core_tests
  SOURCES core/antenna_delay_test.cc core/ds_twr_test.cc core/dw1000_time_test.cc
          core/printable_test.cc core/reference_vectors_test.cc core/sample_validation_test.cc
  LIBS uwb_core)
target_compile_definitions(core_tests PRIVATE
  UWB_VECTORS_CSV="${CMAKE_CURRENT_SOURCE_DIR}/data/ds_twr_exchanges.csv")

uwb_test(client_tests
  SOURCES client/cli_json_test.cc client/cli_time_test.cc client/fleet_file_test.cc
          client/gateway_stream_test.cc
          client/sample_log_test.cc client/simulator_test.cc client/token_file_test.cc
          util/flags_test.cc util/log_test.cc util/rate_limiter_test.cc
  LIBS uwb_sim uwb_client uwb_grpc_client uwb_util)

uwb_test(wire_tests
  SOURCES wire/calibration_convert_test.cc wire/fleet_sample_zone_convert_test.cc
  LIBS uwb_wire)

add_subdirectory(storage)
add_subdirectory(ingest)
add_subdirectory(cli)
add_subdirectory(jobs)
add_subdirectory(live)
add_subdirectory(zones)
add_subdirectory(rpc)
add_subdirectory(mqtt)
add_subdirectory(http)
add_subdirectory(calibration)
add_subdirectory(positioning)
add_subdirectory(bench)
add_subdirectory(soak)
add_subdirectory(hostile)

# The tests the TSan build runs (deploy/sanitize.sh says why these): every one whose threads
# meet — the store's writer and reader pool, the tracker and its watchers, the zone monitor,
# calibration jobs and the PSO's workers, and everything through gRPC, HTTP and MQTT (ingest
# streams, watches, reconnecting gateway clients, the real binary stopped and restarted).
add_custom_target(tsan_tests DEPENDS storage_tests live_tests zone_monitor_tests jobs_tests
  calibration_tests rpc_tests zone_rpc_tests grpc_negative_tests http_tests mqtt_broker_tests)

# The install rules and the BUILD_TESTING option (top-level CMakeLists.txt).
add_test(NAME install.PutsTheBinariesAndTheApiAndBuildTestingOffConfigures
         COMMAND "${CMAKE_COMMAND}" -DBUILD=${PROJECT_BINARY_DIR} -DSOURCE=${PROJECT_SOURCE_DIR}
                 -DWORK=${CMAKE_CURRENT_BINARY_DIR}/install_check -P
                 ${CMAKE_CURRENT_SOURCE_DIR}/install_check.cmake)
set_tests_properties(install.PutsTheBinariesAndTheApiAndBuildTestingOffConfigures
                     PROPERTIES TIMEOUT 300)
