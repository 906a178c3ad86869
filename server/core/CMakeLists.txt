# The pure core: ranging, calibration, positioning, and the domain's records (fleet, fixes, jobs).
# No gRPC, protobuf or SQLite types here.
add_library(uwb_core
  antenna_delay.cc
  csv.cc
  ds_twr.cc
  fleet.cc
  printable.cc
  sample_validation.cc
)
target_include_directories(uwb_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_core PUBLIC absl::status absl::statusor absl::strings absl::str_format
  Eigen3::Eigen)
uwb_strict(uwb_core)
