# Client side: the CSV sample log, the gRPC client library, uwbctl, the simulator and uwb-sim.
add_library(uwb_client fleet_file.cc sample_log.cc)
target_include_directories(uwb_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_client PUBLIC uwb_core)
uwb_strict(uwb_client)

# The C++ client library: connections, the at-least-once gateway stream, backup downloads.
add_library(uwb_grpc_client backup.cc calibration_request.cc cli_json.cc cli_time.cc connection.cc
  gateway_stream.cc)
target_link_libraries(uwb_grpc_client PUBLIC uwb_client uwb_wire uwb_calibration_model uwb_proto uwb_util gRPC::grpc++
  absl::time)
uwb_strict(uwb_grpc_client)

add_executable(uwbctl uwbctl/main.cc uwbctl/backup_command.cc uwbctl/calibration_commands.cc
  uwbctl/fleet_commands.cc uwbctl/ingest_command.cc uwbctl/positions_commands.cc)
target_sources(uwbctl PRIVATE uwbctl/zones_commands.cc)
target_link_libraries(uwbctl PRIVATE uwb_grpc_client uwb_calibration_model uwb_util)
uwb_strict(uwbctl)

add_library(uwb_sim
  sim/evaluate.cc
  sim/radio.cc
  sim/scenario.cc
  sim/truth.cc
  sim/truth_io.cc
)
target_link_libraries(uwb_sim PUBLIC uwb_client uwb_core PRIVATE uwb_proto)
uwb_strict(uwb_sim)

add_executable(uwb-sim sim/main.cc sim/live_gateway.cc)
target_link_libraries(uwb-sim PRIVATE uwb_sim uwb_grpc_client uwb_proto uwb_util)
uwb_strict(uwb-sim)
