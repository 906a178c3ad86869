# The zone monitor: runs the zones core on the live tracker's fixes, stores and publishes the
# events. No gRPC.
add_library(uwb_zones zone_monitor.cc)
target_include_directories(uwb_zones PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_zones PUBLIC uwb_zones_core uwb_live uwb_storage uwb_util)
uwb_strict(uwb_zones)
