# Benchmark programs: each prints its rates and the ratio against a baseline measured in the
# same run. They are built with the tests but not run by CTest (timing is not a test).
add_executable(ads_tof_bench ads_tof_bench.cc)
target_link_libraries(ads_tof_bench PRIVATE uwb_core benchmark::benchmark)
uwb_strict(ads_tof_bench)
