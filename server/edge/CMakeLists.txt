# What every listener of the server shares (gRPC, HTTP): listen addresses and TLS files, bearer
# tokens and the one role table, per-gateway stream limits and ingest counters.
add_library(uwb_edge
  accept_guard.cc
  auth.cc
  call_method.cc
  ingest_counters.cc
  listen_address.cc
  roles.cc
  stream_limits.cc
  tls_files.cc
)
target_include_directories(uwb_edge PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_edge PUBLIC uwb_core uwb_util gRPC::grpc++ OpenSSL::SSL OpenSSL::Crypto
  absl::status absl::statusor absl::strings absl::span)
uwb_strict(uwb_edge)
# accept_guard.cc defines accept4 for the process: exported from every executable that links
# the edge, so that gRPC's calls from its shared library reach it (see accept_guard.h).
target_link_options(uwb_edge INTERFACE "LINKER:--export-dynamic-symbol=accept4")
