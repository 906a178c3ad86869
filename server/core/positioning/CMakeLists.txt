# Positioning: a tag's clock and ranging epochs, trilateration from calibrated ranges, the fix
# checks, the tracking filter, and an epoch solved into a fix. Pure C++ (Eigen).
add_library(uwb_positioning checked_fix.cc epoch_fix.cc tag_clock.cc tag_epochs.cc
  tracking_filter.cc trilateration.cc)
target_link_libraries(uwb_positioning PUBLIC uwb_core Eigen3::Eigen absl::status absl::statusor
  absl::strings)
uwb_strict(uwb_positioning)
