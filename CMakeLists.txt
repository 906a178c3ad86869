cmake_minimum_required(VERSION 3.25)
project(uwb_fleet LANGUAGES CXX VERSION 0.1.0)

# Release by default: the benchmarks and the demo are meaningless in Debug.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# Sanitizer builds (issue 15): UWB_SANITIZE=address,undefined or thread instruments every
# target of this tree (the Debian libraries stay uninstrumented); UWB_FUZZ=ON (clang only)
# builds the libFuzzer targets in tests/fuzz under ASan+UBSan. Both go in their own build folder
# (see deploy/sanitize.sh and tests/fuzz/run.sh).
set(UWB_SANITIZE "" CACHE STRING "sanitizers for every target: address,undefined or thread")
option(UWB_FUZZ "build the libFuzzer targets (clang), with ASan and UBSan" OFF)
if(UWB_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "UWB_FUZZ needs clang (CXX=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  set(UWB_SANITIZE "address,undefined")
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(UWB_SANITIZE)
  add_compile_options(-fsanitize=${UWB_SANITIZE} -fno-sanitize-recover=all
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=${UWB_SANITIZE})
  if(UWB_SANITIZE STREQUAL "thread")
    add_compile_options(-fsanitize-ignorelist=${PROJECT_SOURCE_DIR}/deploy/tsan-ignorelist.txt)
  endif()
endif()

# Every dependency is a Debian 12 package found the ordinary way; nothing is downloaded.
find_package(Threads REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
# libssl-dev: checks the TLS key against its certificate before gRPC loads them, and the SHA-256
# of streamed backups.
find_package(OpenSSL REQUIRED)
find_package(Eigen3 3.4 CONFIG REQUIRED)
find_package(SQLite3 REQUIRED)
# The tests, benchmarks and evaluation programs (and GoogleTest, Google Benchmark with them);
# OFF builds only the three binaries and their libraries.
option(BUILD_TESTING "build the tests, benchmarks and evaluation programs" ON)
if(BUILD_TESTING)
  find_package(GTest CONFIG REQUIRED)
  find_package(benchmark CONFIG REQUIRED)
endif()
include(GNUInstallDirs)

# Warnings are errors on project code only; generated protobuf code is compiled without them.
function(uwb_strict target)
  # -Wno-restrict: GCC 12 reports false positives inside std::string at -O2 (GCC PR 105329).
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Werror
                         $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict>)
  # A unity build includes each .cc into one file, so GCC takes a class of a .cc that holds an
  # anonymous-namespace type for one declared in a header (-Wsubobject-linkage); it is not.
  if(CMAKE_UNITY_BUILD AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(${target} PRIVATE -Wno-subobject-linkage)
  endif()
endfunction()

add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(storage)
add_subdirectory(client)
if(BUILD_TESTING)
  enable_testing()
  add_subdirectory(tests)
endif()
if(UWB_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

# `cmake --install build --prefix /usr/local`: the binaries, and the API's .proto files for
# clients in other languages.
install(TARGETS uwb-server uwbctl uwb-sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY proto/uwb/v1 DESTINATION ${CMAKE_INSTALL_DATADIR}/uwb/proto/uwb
        FILES_MATCHING PATTERN "*.proto")

# Every program the test command runs — the tests, the binaries they start, the soak, the fuzz
# targets — and none of the benchmarks or evaluation programs: what the sanitizer builds need.
get_property(uwb_test_programs GLOBAL PROPERTY UWB_TEST_PROGRAMS)
add_custom_target(test_programs DEPENDS ${uwb_test_programs} uwb-server uwbctl uwb-sim)
