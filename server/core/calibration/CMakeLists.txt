# The calibration engine: pure C++ (Eigen), no gRPC, protobuf or SQLite.
add_library(uwb_calibration
  baseline_methods.cc
  calibrate.cc
  dataset.cc
  mixture_method.cc
  observability.cc
  paper_method.cc
  problem.cc
  pso.cc
  reference.cc
  report.cc
  robust_method.cc
  verdict.cc
)
target_link_libraries(uwb_calibration PUBLIC uwb_core Eigen3::Eigen absl::status absl::statusor
  absl::strings absl::str_format Threads::Threads)
uwb_strict(uwb_calibration)
