# Positioning: trilateration of tags from calibrated ranges. Pure C++ (Eigen).
add_library(uwb_positioning trilateration.cc checked_fix.cc tracking_filter.cc)
target_link_libraries(uwb_positioning PUBLIC uwb_core Eigen3::Eigen absl::status absl::statusor
  absl::strings)
uwb_strict(uwb_positioning)
