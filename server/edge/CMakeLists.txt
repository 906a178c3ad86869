# What every listener of the server shares (gRPC, HTTP): listen addresses and TLS files, bearer
# tokens and the one role table, per-gateway stream limits and ingest counters.
add_library(uwb_edge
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
