# Benchmark programs: each prints its rates and the ratio against a baseline measured in the
# same run. They are built with the tests but not run by CTest (timing is not a test).
add_executable(ads_tof_bench ads_tof_bench.cc)
target_link_libraries(ads_tof_bench PRIVATE uwb_core benchmark::benchmark)
uwb_strict(ads_tof_bench)

add_executable(ingest_bench ingest_bench.cc)
target_link_libraries(ingest_bench PRIVATE uwb_grpc_client uwb_wire uwb_storage uwb_sim)
target_compile_definitions(ingest_bench PRIVATE UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>")
add_dependencies(ingest_bench uwb-server)
uwb_strict(ingest_bench)

add_executable(calibration_e2e_bench calibration_e2e_bench.cc)
target_link_libraries(calibration_e2e_bench PRIVATE uwb_jobs uwb_storage uwb_calibration)
uwb_strict(calibration_e2e_bench)

add_executable(distinct_ids_bench distinct_ids_bench.cc)
target_link_libraries(distinct_ids_bench PRIVATE uwb_server uwb_grpc_client uwb_sim)
uwb_strict(distinct_ids_bench)

# 1000 tags at 10 Hz through the MQTT feed to a real mosquitto: latency and ingest with vs
# without MQTT (needs Debian's mosquitto at run time).
add_executable(mqtt_bench mqtt_bench.cc ../mqtt/broker.cc)
target_link_libraries(mqtt_bench PRIVATE uwb_test_server uwb_sim PkgConfig::MOSQUITTO)
uwb_strict(mqtt_bench)
add_executable(fix_bench fix_bench.cc)
target_link_libraries(fix_bench PRIVATE uwb_positioning benchmark::benchmark)
uwb_strict(fix_bench)

add_executable(live_bench live_bench.cc)
target_link_libraries(live_bench PRIVATE uwb_server uwb_grpc_client)
uwb_strict(live_bench)

add_executable(feed_bench feed_bench.cc)
target_link_libraries(feed_bench PRIVATE uwb_server uwb_grpc_client uwb_sim PkgConfig::TEST_HTTPLIB)
uwb_strict(feed_bench)
