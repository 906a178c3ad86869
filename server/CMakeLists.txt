add_subdirectory(core)
add_subdirectory(core/calibration)
add_subdirectory(util)
add_subdirectory(jobs)
add_subdirectory(rpc)

add_executable(uwb-server main.cc)
target_link_libraries(uwb-server PRIVATE uwb_rpc uwb_util)
uwb_strict(uwb-server)
