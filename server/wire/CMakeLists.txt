# The wire layer: proto <-> domain conversions and the absl <-> gRPC status mapping, shared by
# every edge of the server (gRPC, HTTP, MQTT) and by the client library. Pure functions over the
# core's types and the generated messages; no store, no services.
add_library(uwb_wire
  calibration_convert.cc
  fleet_convert.cc
  position_convert.cc
  sample_convert.cc
  status.cc
  zone_convert.cc
)
target_include_directories(uwb_wire PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_wire PUBLIC uwb_core uwb_calibration_model uwb_zones_core uwb_proto
  gRPC::grpc++)
uwb_strict(uwb_wire)
