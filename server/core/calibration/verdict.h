// A quality verdict on a calibration result before anyone activates it: are the residuals at
// the expected ranging noise, are the delays physically plausible, do the reference distances
// agree with each other? good / suspect / bad with one reason per finding. Pure; thread-safe.
#pragma once

#include "server/core/calibration/result.h"

namespace uwb::calibration {

struct VerdictLimits {
  // DW1000 total delays sit near DecaWave's default (2 x 16436 ticks) within a few hundred
  // ticks (unit spread sigma ~ 40); beyond these a reference or the data is wrong.
  double nominal_delay_ticks = 32872;
  double suspect_delay_offset_ticks = 400;
  double bad_delay_offset_ticks = 1000;
  // A pair's median eq. (9) error after calibration: the pair sums must agree with the devices'
  // delays (reference consistency). The noise of a median of >= 20 samples is ~1 cm.
  double suspect_pair_error_m = 0.10;
  double bad_pair_error_m = 0.30;
  // A pair's robust residual spread (1.4826 MAD) against LOS ranging noise (2-5 cm).
  double expected_noise_m = 0.05;
  double suspect_noise_factor = 3;
  int max_reasons_per_check = 3;  // the worst few, then a count of the rest
};

// Needs result.pairs' median_error_after_m and robust_std_after_m (filled by Calibrate).
Verdict AssessCalibration(const CalibrationResult& result, const VerdictLimits& limits = {});

}  // namespace uwb::calibration
