# The contract, package uwb.v1. Generated code lands in the build tree under proto/uwb/v1/.
add_library(uwb_proto
  uwb/v1/simulation.proto
)
target_link_libraries(uwb_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(uwb_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET uwb_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
