# Tests of trilateration (server/core/positioning/), against exact geometry, Monte Carlo noise
# and the simulator's tag trajectories.
uwb_test(positioning_tests
  SOURCES trilateration_test.cc checked_fix_test.cc tracking_filter_test.cc
  LIBS uwb_positioning uwb_sim)

# Not a test: prints before/after accuracy per case and seed, and the Table 2 analogue.
add_executable(positioning_eval positioning_eval.cc)
target_link_libraries(positioning_eval PRIVATE uwb_positioning uwb_calibration uwb_sim)
uwb_strict(positioning_eval)

# Not a test: raw vs filtered error against speed, line of sight and NLOS (issue 10 #5).
add_executable(tracking_eval tracking_eval.cc)
target_link_libraries(tracking_eval PRIVATE uwb_positioning uwb_sim)
uwb_strict(tracking_eval)
