# The HTTP/JSON edge of the server (Boost.Beast on Asio, Debian's libboost1.81-dev, header-only):
# REST resources over the gRPC services, the SSE push feed, /metrics and the health probes.
find_package(Boost 1.81 REQUIRED CONFIG COMPONENTS headers)
find_package(OpenSSL REQUIRED)
find_package(Threads REQUIRED)

add_library(uwb_http_text json.cc metrics_text.cc query_params.cc)
target_include_directories(uwb_http_text PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_http_text PUBLIC uwb_core uwb_proto uwb_proto_json absl::time absl::strings)
uwb_strict(uwb_http_text)

# The live map page (static/) built into the binary: embed_static.cmake turns the files into a
# generated source at build time (CMake only), rerun whenever one of them changes.
set(UWB_STATIC_FILES index.html map.js map.css)
list(TRANSFORM UWB_STATIC_FILES PREPEND "${CMAKE_CURRENT_SOURCE_DIR}/static/"
  OUTPUT_VARIABLE UWB_STATIC_PATHS)
string(REPLACE ";" "," UWB_STATIC_LIST "${UWB_STATIC_FILES}")
add_custom_command(
  OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/static_files.cc"
  COMMAND "${CMAKE_COMMAND}" "-DSTATIC_DIR=${CMAKE_CURRENT_SOURCE_DIR}/static"
          "-DFILES=${UWB_STATIC_LIST}" "-DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/static_files.cc"
          -P "${CMAKE_CURRENT_SOURCE_DIR}/embed_static.cmake"
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/embed_static.cmake" ${UWB_STATIC_PATHS}
  COMMENT "Embedding the map page (server/http/static/)"
  VERBATIM)

add_library(uwb_http api_routes.cc feed.cc http_server.cc listener.cc message.cc metrics.cc
  reply.cc router.cc site.cc static_routes.cc worker_pool.cc
  "${CMAKE_CURRENT_BINARY_DIR}/static_files.cc")
target_link_libraries(uwb_http PUBLIC uwb_http_text uwb_edge uwb_wire uwb_live uwb_zones uwb_storage uwb_util
  Boost::headers OpenSSL::SSL Threads::Threads)
uwb_strict(uwb_http)
