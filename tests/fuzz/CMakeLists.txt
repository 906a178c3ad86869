# libFuzzer targets (UWB_FUZZ=ON, clang): each links the project's own code under ASan+UBSan and
# checks invariants, not only "no crash". tests/fuzz/run.sh runs each for a bounded time from its
# seed corpus in corpus/<name>/.
function(uwb_fuzz name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  uwb_strict(${name})
  list(APPEND UWB_FUZZ_TARGETS ${name})
  set(UWB_FUZZ_TARGETS ${UWB_FUZZ_TARGETS} PARENT_SCOPE)
  set_property(GLOBAL APPEND PROPERTY UWB_TEST_PROGRAMS ${name})
endfunction()

uwb_fuzz(ds_twr_fuzz SOURCES ds_twr_fuzz.cc LIBS uwb_core)
uwb_fuzz(reference_fuzz SOURCES reference_fuzz.cc LIBS uwb_calibration_model)
uwb_fuzz(sample_batch_fuzz SOURCES sample_batch_fuzz.cc LIBS uwb_ingest uwb_wire)
uwb_fuzz(sample_log_fuzz SOURCES sample_log_fuzz.cc LIBS uwb_client)
uwb_fuzz(fleet_file_fuzz SOURCES fleet_file_fuzz.cc LIBS uwb_client)
uwb_fuzz(flags_fuzz SOURCES flags_fuzz.cc LIBS uwb_util)
# The client's token parser by its own source, not uwb_grpc_client: that would bring the
# generated protos into this instrumented tree for one small function.
uwb_fuzz(token_file_fuzz
  SOURCES token_file_fuzz.cc ${PROJECT_SOURCE_DIR}/client/connection.cc
  LIBS uwb_edge uwb_util gRPC::grpc++)

# The HTTP edge below its transport (target, query, headers, JSON bodies) and the MQTT payloads.
uwb_fuzz(http_request_fuzz
  SOURCES http_request_fuzz.cc ${PROJECT_SOURCE_DIR}/server/http/message.cc
          ${PROJECT_SOURCE_DIR}/server/http/reply.cc
  LIBS uwb_http_text uwb_edge)
uwb_fuzz(mqtt_payload_fuzz SOURCES mqtt_payload_fuzz.cc LIBS uwb_mqtt_core)

add_custom_target(fuzz_all DEPENDS ${UWB_FUZZ_TARGETS})
