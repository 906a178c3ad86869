# Zones: the pure core (polygons, occupancy state machine) and the monitor that runs it on the
# live tracker's fixes against a real store.
uwb_test(zones_tests
  SOURCES zone_test.cc occupancy_test.cc
  LIBS uwb_zones_core)

uwb_test(zone_monitor_tests
  SOURCES zone_monitor_test.cc
  LIBS uwb_zones)
target_include_directories(zone_monitor_tests PRIVATE ${PROJECT_SOURCE_DIR})
