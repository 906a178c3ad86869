# Tests of the calibration engine (server/core/calibration/).
