# What a calibration produces and the method names: no solver, so the store, the API and uwbctl
# read results without linking the engine.
add_library(uwb_calibration_result result.cc)
target_link_libraries(uwb_calibration_result PUBLIC uwb_core absl::status absl::statusor
  absl::strings)
uwb_strict(uwb_calibration_result)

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
target_link_libraries(uwb_calibration PUBLIC uwb_calibration_result uwb_core Eigen3::Eigen absl::status absl::statusor
  absl::strings absl::str_format Threads::Threads)
uwb_strict(uwb_calibration)
