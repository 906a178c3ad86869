# Tests of the calibration engine (server/core/calibration/), its evaluation against the
# simulator (calibration_eval, prints tables) and its benchmark (calibration_bench).
add_executable(calibration_eval calibration_eval.cc)
target_link_libraries(calibration_eval PRIVATE uwb_calibration uwb_sim)
uwb_strict(calibration_eval)

# Issue 10 items 7-9: paper vs the exact minimiser, one heavily NLOS device, z-scores by NLOS.
add_executable(calibration_nlos_eval calibration_nlos_eval.cc)
target_link_libraries(calibration_nlos_eval PRIVATE uwb_calibration uwb_sim)
uwb_strict(calibration_nlos_eval)

uwb_test(calibration_tests
  SOURCES calibrate_test.cc dataset_test.cc methods_test.cc observability_test.cc
          paper_method_test.cc pso_test.cc reference_test.cc report_test.cc robust_method_test.cc
          verdict_test.cc
  LIBS uwb_calibration uwb_sim)
target_compile_definitions(calibration_tests PRIVATE UWB_README="${PROJECT_SOURCE_DIR}/README.md")

# Not a test: timing is printed, not asserted.
add_executable(calibration_bench calibration_bench.cc)
target_link_libraries(calibration_bench PRIVATE uwb_calibration)
uwb_strict(calibration_bench)
