add_subdirectory(core)
add_subdirectory(core/calibration)
add_subdirectory(util)
