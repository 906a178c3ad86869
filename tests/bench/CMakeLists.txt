# Benchmark programs: each prints its rates and the ratio against a baseline measured in the
# same run. They are built with the tests but not run by CTest (timing is not a test).
add_executable(ads_tof_bench ads_tof_bench.cc)
target_link_libraries(ads_tof_bench PRIVATE uwb_core benchmark::benchmark)
uwb_strict(ads_tof_bench)

add_executable(ingest_bench ingest_bench.cc)
target_link_libraries(ingest_bench PRIVATE uwb_grpc_client uwb_rpc_convert uwb_storage uwb_sim)
target_compile_definitions(ingest_bench PRIVATE UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>")
add_dependencies(ingest_bench uwb-server)
uwb_strict(ingest_bench)

add_executable(calibration_e2e_bench calibration_e2e_bench.cc)
target_link_libraries(calibration_e2e_bench PRIVATE uwb_jobs uwb_storage uwb_calibration)
uwb_strict(calibration_e2e_bench)

add_executable(distinct_ids_bench distinct_ids_bench.cc)
target_link_libraries(distinct_ids_bench PRIVATE uwb_server uwb_grpc_client uwb_sim)
uwb_strict(distinct_ids_bench)

add_executable(feed_bench feed_bench.cc)
target_link_libraries(feed_bench PRIVATE uwb_server uwb_grpc_client uwb_sim)
uwb_strict(feed_bench)
