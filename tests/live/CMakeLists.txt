#The live position tracker against a real store in a temporary folder; its tag clock and
#epochs as pure units; live fixes end to end through an in - process server.
uwb_test(
    live_tests SOURCES position_tracker_test.cc tag_clock_test.cc tag_epochs_test.cc LIBS uwb_live)
