add_subdirectory(core)
add_subdirectory(core/calibration)
add_subdirectory(core/positioning)
add_subdirectory(core/zones)
add_subdirectory(util)
add_subdirectory(wire)
add_subdirectory(edge)
add_subdirectory(ingest)
add_subdirectory(jobs)
add_subdirectory(live)
add_subdirectory(mqtt)
add_subdirectory(zones)
add_subdirectory(rpc)
add_subdirectory(http)

# The assembled server (UwbServer): the store, the jobs, the live tracker and every edge that is
# configured (gRPC always; HTTP and MQTT on their flags). Tests start it in-process.
add_library(uwb_server uwb_server.cc)
target_link_libraries(uwb_server PUBLIC uwb_rpc uwb_http uwb_mqtt gRPC::grpc++_reflection)
uwb_strict(uwb_server)

add_executable(uwb-server main.cc)
target_link_libraries(uwb-server PRIVATE uwb_server uwb_util)
uwb_strict(uwb-server)
