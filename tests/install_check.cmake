# ctest: `cmake --install` puts the three binaries and the API's .proto files under a prefix, and
# a tree configured with BUILD_TESTING=OFF needs neither GoogleTest nor the tests.
# cmake -DBUILD=<build dir> -DSOURCE=<source dir> -DWORK=<scratch dir> -P install_check.cmake
file(REMOVE_RECURSE "${WORK}")
execute_process(COMMAND "${CMAKE_COMMAND}" --install "${BUILD}" --prefix "${WORK}/prefix"
                RESULT_VARIABLE installed OUTPUT_QUIET)
if(NOT installed EQUAL 0)
  message(FATAL_ERROR "cmake --install failed (${installed})")
endif()
foreach(path bin/uwb-server bin/uwbctl bin/uwb-sim share/uwb/proto/uwb/v1/ingest.proto
             share/uwb/proto/uwb/v1/calibration.proto)
  if(NOT EXISTS "${WORK}/prefix/${path}")
    message(FATAL_ERROR "cmake --install did not install ${path}")
  endif()
endforeach()
if(EXISTS "${WORK}/prefix/share/uwb/proto/uwb/simulation")
  message(FATAL_ERROR "the simulator's proto is not part of the installed API")
endif()
execute_process(COMMAND "${CMAKE_COMMAND}" -S "${SOURCE}" -B "${WORK}/no-tests" -DBUILD_TESTING=OFF
                RESULT_VARIABLE configured OUTPUT_VARIABLE out ERROR_VARIABLE out)
if(NOT configured EQUAL 0)
  message(FATAL_ERROR "configuring with BUILD_TESTING=OFF failed:\n${out}")
endif()
file(READ "${WORK}/no-tests/Makefile" makefile)
if(makefile MATCHES "core_tests")
  message(FATAL_ERROR "BUILD_TESTING=OFF still has the test programs")
endif()
file(REMOVE_RECURSE "${WORK}")
