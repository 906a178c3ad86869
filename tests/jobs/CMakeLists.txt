# Calibration jobs on their worker threads against a real store, without gRPC: the TSan stage
# runs these (deploy/sanitize.sh).
uwb_test(jobs_tests
  SOURCES calibration_jobs_test.cc
  LIBS uwb_jobs uwb_sim)
