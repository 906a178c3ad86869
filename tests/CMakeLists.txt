include(GoogleTest)

# One test binary per module; each source file is the tests of one unit.
add_executable(core_tests
  core/antenna_delay_test.cc
  core/ds_twr_test.cc
  core/dw1000_time_test.cc
  core/reference_vectors_test.cc
)
target_link_libraries(core_tests PRIVATE uwb_core GTest::gtest_main)
target_compile_definitions(core_tests PRIVATE
  UWB_VECTORS_CSV="${PROJECT_SOURCE_DIR}/../shared/vectors/ds_twr_exchanges.csv")
uwb_strict(core_tests)
gtest_discover_tests(core_tests)

add_executable(client_tests
  client/sample_log_test.cc
  client/simulator_test.cc
  util/flags_test.cc
)
target_link_libraries(client_tests PRIVATE uwb_sim uwb_client uwb_util GTest::gtest_main)
uwb_strict(client_tests)
gtest_discover_tests(client_tests)

add_executable(ads_tof_bench bench/ads_tof_bench.cc)
target_link_libraries(ads_tof_bench PRIVATE uwb_core benchmark::benchmark)
uwb_strict(ads_tof_bench)
