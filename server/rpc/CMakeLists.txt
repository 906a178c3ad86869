# The gRPC edge of the server: thin handlers that convert proto <-> domain and call the core and
# the store. Nothing here does maths.
add_library(uwb_rpc_convert position_convert.cc reference_spec.cc sample_convert.cc status.cc)
target_include_directories(uwb_rpc_convert PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_rpc_convert PUBLIC uwb_core uwb_storage uwb_proto)
uwb_strict(uwb_rpc_convert)

add_library(uwb_rpc
  admin_service.cc
  auth.cc
  call_method.cc
  calibration_convert.cc
  calibration_service.cc
  fleet_convert.cc
  fleet_service.cc
  ingest_counters.cc
  ingest_service.cc
  listen_address.cc
  malformed_request.cc
  positioning_service.cc
  roles.cc
  stream_limits.cc
  tls_files.cc
  zone_convert.cc
  zone_service.cc
)
target_link_libraries(uwb_rpc PUBLIC uwb_rpc_convert uwb_jobs uwb_live uwb_zones uwb_mqtt uwb_ingest uwb_storage uwb_util uwb_proto
  gRPC::grpc++ gRPC::grpc++_reflection OpenSSL::SSL OpenSSL::Crypto)
uwb_strict(uwb_rpc)

# The assembled uwb-server (UwbServer): the gRPC services and, when configured, the HTTP listener.
add_library(uwb_server server.cc)
target_link_libraries(uwb_server PUBLIC uwb_rpc uwb_http)
uwb_strict(uwb_server)
