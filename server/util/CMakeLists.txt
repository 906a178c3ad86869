# Small shared utilities of the binaries (flag parsing, structured logs, rate limits, SHA-256).
# No domain logic.
add_library(uwb_util flags.cc log.cc rate_limiter.cc sha256.cc)
target_include_directories(uwb_util PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_util PUBLIC uwb_core absl::status absl::statusor absl::strings absl::str_format
  PRIVATE OpenSSL::Crypto)
uwb_strict(uwb_util)
