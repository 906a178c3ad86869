# Small shared utilities of the binaries (flag parsing, structured logs, rate limits, SHA-256).
# No domain logic.
add_library(uwb_util flags.cc log.cc rate_limiter.cc sha256.cc)
target_include_directories(uwb_util PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_util PUBLIC uwb_core absl::status absl::statusor absl::strings absl::str_format
  PRIVATE OpenSSL::Crypto)
uwb_strict(uwb_util)

# --version of every binary: the project version and the git revision at configure time.
execute_process(COMMAND git describe --always --dirty --abbrev=12
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE UWB_GIT_REVISION
  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT UWB_GIT_REVISION)
  set(UWB_GIT_REVISION unknown)
endif()
set_source_files_properties(flags.cc PROPERTIES COMPILE_DEFINITIONS
  "UWB_VERSION=\"${PROJECT_VERSION}\";UWB_GIT_REVISION=\"${UWB_GIT_REVISION}\"")
