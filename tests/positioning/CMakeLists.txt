# Tests of trilateration (server/core/positioning/), against exact geometry, Monte Carlo noise
# and the simulator's tag trajectories.
uwb_test(positioning_tests
  SOURCES trilateration_test.cc
  LIBS uwb_positioning uwb_sim)
