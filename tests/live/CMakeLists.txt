# The live position tracker against a real store in a temporary folder; its history writer as a
# unit; a replayed log end to end through an in-process server.
uwb_test(live_tests
  SOURCES position_tracker_test.cc fix_writer_test.cc
          live_replay_test.cc gateway_linger_test.cc tracking_live_test.cc
  LIBS uwb_live uwb_test_server uwb_sim)
