# The live position tracker against a real store in a temporary folder.
uwb_test(live_tests
  SOURCES position_tracker_test.cc
  LIBS uwb_live)
