#The pure core : ranging, calibration, positioning.No gRPC, protobuf or SQLite types here.
add_library(uwb_core antenna_delay.cc ds_twr.cc calibration_job.cc fleet.cc printable
                .cc sample_validation.cc)
    target_include_directories(uwb_core PUBLIC ${PROJECT_SOURCE_DIR}) target_link_libraries(
        uwb_core PUBLIC absl::status absl::statusor absl::strings absl::str_format Eigen3::Eigen)
        uwb_strict(uwb_core)
