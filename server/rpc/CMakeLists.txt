# The gRPC edge of the server: thin handlers that convert proto <-> domain and call the core and
# the store. Nothing here does maths.
add_library(uwb_rpc
  admin_service.cc
  calibration_request.cc
  calibration_service.cc
  fleet_service.cc
  ingest_service.cc
  malformed_request.cc
  paging.cc
  positioning_service.cc
  zone_service.cc
)
target_link_libraries(uwb_rpc PUBLIC uwb_edge uwb_wire uwb_jobs uwb_live uwb_zones uwb_ingest
  uwb_storage uwb_util uwb_proto gRPC::grpc++)
uwb_strict(uwb_rpc)
