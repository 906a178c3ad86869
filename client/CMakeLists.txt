# Client side: the CSV sample log, the simulator library and the uwb-sim binary.
add_library(uwb_client sample_log.cc)
target_include_directories(uwb_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_client PUBLIC uwb_core)
uwb_strict(uwb_client)

add_library(uwb_sim
  sim/evaluate.cc
  sim/radio.cc
  sim/scenario.cc
  sim/truth.cc
  sim/truth_io.cc
)
target_link_libraries(uwb_sim PUBLIC uwb_client uwb_core PRIVATE uwb_proto)
uwb_strict(uwb_sim)

add_executable(uwb-sim sim/main.cc)
target_link_libraries(uwb-sim PRIVATE uwb_sim uwb_util)
uwb_strict(uwb-sim)
