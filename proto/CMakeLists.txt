# The contract, package uwb.v1 (and the simulator's truth file, uwb.simulation.v1). Generated
# code lands in the build tree under proto/uwb/.
add_library(uwb_proto
  grpc/health/v1/health.proto
  uwb/v1/admin.proto
  uwb/v1/calibration.proto
  uwb/v1/common.proto
  uwb/v1/fleet.proto
  uwb/v1/ingest.proto
  uwb/v1/mqtt.proto
  uwb/v1/positioning.proto
  uwb/v1/zones.proto
  uwb/simulation/v1/simulation.proto
)
target_link_libraries(uwb_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(uwb_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET uwb_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
protobuf_generate(TARGET uwb_proto LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
# Generated files define file-local tables under the same names: never one unity file.
set_target_properties(uwb_proto PROPERTIES UNITY_BUILD OFF)

# One JSON printer for the HTTP API, the push feed and MQTT payloads (json.h).
add_library(uwb_proto_json json.cc)
target_include_directories(uwb_proto_json PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_proto_json PUBLIC uwb_proto absl::statusor absl::strings)
uwb_strict(uwb_proto_json)
