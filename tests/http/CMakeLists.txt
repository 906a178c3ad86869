# The HTTP API over real HTTP on loopback against the in-process server (real SQLite, data fed
# through real gRPC ingest); /metrics checked with Debian's python3-prometheus-client parser.
# Debian's interpreter, where python3-prometheus-client is installed (not a venv's on PATH).
# Not required to configure: the container image builds only the binaries, without Python; the
# metrics test fails naming the interpreter when it is missing (install-deps.sh installs it).
find_program(UWB_TEST_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT UWB_TEST_PYTHON)
  set(UWB_TEST_PYTHON /usr/bin/python3)
endif()

add_library(uwb_http_fixture http_fixture.cc)
target_link_libraries(uwb_http_fixture PUBLIC uwb_test_server uwb_sim uwb_http PkgConfig::TEST_HTTPLIB)
uwb_strict(uwb_http_fixture)

uwb_test(http_tests
  SOURCES http_api_test.cc feed_test.cc metrics_test.cc metrics_text_test.cc proto_json_test.cc
          query_params_test.cc tls_test.cc
          zones_http_test.cc static_routes_test.cc hostile_http_test.cc listener_test.cc
          ${PROJECT_SOURCE_DIR}/tests/rpc/server_process.cc
  LIBS uwb_http_fixture)
target_compile_definitions(http_tests PRIVATE
  UWB_PYTHON="${UWB_TEST_PYTHON}"
  UWB_PARSE_METRICS="${CMAKE_CURRENT_SOURCE_DIR}/parse_metrics.py"
  # The map page's sources, which the embedded files must equal; the binary for flag refusals.
  UWB_STATIC_DIR="${PROJECT_SOURCE_DIR}/server/http/static"
  UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>")
add_dependencies(http_tests uwb-server)
