# The HTTP/JSON edge of the server (cpp-httplib, Debian's libcpp-httplib-dev): REST resources over
# the gRPC services, the SSE push feed, /metrics and the health probes.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPPHTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

add_library(uwb_http_text json.cc metrics_text.cc query_params.cc)
target_include_directories(uwb_http_text PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_http_text PUBLIC uwb_proto absl::time absl::strings)
uwb_strict(uwb_http_text)

add_library(uwb_http api_routes.cc feed.cc http_server.cc metrics.cc reply.cc)
target_link_libraries(uwb_http PUBLIC uwb_http_text uwb_rpc uwb_live uwb_zones uwb_storage uwb_util
  PkgConfig::CPPHTTPLIB)
uwb_strict(uwb_http)
