# Calibration jobs: the store feeds the pure engine on worker threads. No gRPC here.
add_library(uwb_jobs calibration_jobs.cc dataset_feed.cc)
target_include_directories(uwb_jobs PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_jobs PUBLIC uwb_calibration uwb_storage uwb_util)
uwb_strict(uwb_jobs)
