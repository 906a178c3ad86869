# Tests of positioning (server/core/positioning/): a tag's clock and epochs, trilateration against
# exact geometry, Monte Carlo noise and the simulator's tag trajectories, epochs into fixes.
uwb_test(positioning_tests
  SOURCES checked_fix_test.cc epoch_fix_test.cc tag_clock_test.cc tag_epochs_test.cc
          tracking_filter_test.cc trilateration_test.cc
  LIBS uwb_positioning uwb_sim)

# Not a test: prints before/after accuracy per case and seed, and the Table 2 analogue.
add_executable(positioning_eval positioning_eval.cc)
target_link_libraries(positioning_eval PRIVATE uwb_positioning uwb_calibration uwb_sim)
uwb_strict(positioning_eval)

# Not a test: raw vs filtered error against speed, line of sight and NLOS (issue 10 #5).
add_executable(tracking_eval tracking_eval.cc)
target_link_libraries(tracking_eval PRIVATE uwb_positioning uwb_sim)
uwb_strict(tracking_eval)
