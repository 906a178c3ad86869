# Zones (geofencing): polygon validation and geometry, and the per-(tag, zone) occupancy state
# machine with hysteresis and minimum dwell. Pure C++.
add_library(uwb_zones_core zone.cc occupancy.cc)
target_link_libraries(uwb_zones_core PUBLIC uwb_core absl::status absl::strings
  absl::flat_hash_map)
uwb_strict(uwb_zones_core)
