# What a calibration is asked and produces: method names, reference distances, results and their
# reports. No solver, so the store, the API and uwbctl use them without linking the engine.
add_library(uwb_calibration_model job.cc methods.cc reference.cc report.cc result.cc)
target_link_libraries(uwb_calibration_model PUBLIC uwb_core absl::status absl::statusor
  absl::strings absl::str_format)
uwb_strict(uwb_calibration_model)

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
  robust_method.cc
  verdict.cc
)
target_link_libraries(uwb_calibration PUBLIC uwb_calibration_model uwb_core Eigen3::Eigen absl::status absl::statusor
  absl::strings absl::str_format Threads::Threads)
uwb_strict(uwb_calibration)
