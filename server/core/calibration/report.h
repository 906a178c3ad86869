// Reports of calibration results for people and for files: per device delays, and the
// paper's Table 1 layout (one row per pair, one column per method: mean range error through
// eq. (9)) built by combining results of several methods on the same dataset; CSV exports of
// both (long format: one row per method and device / pair). Pure functions; thread-safe.
#pragma once

#include <string>
#include <vector>

#include "server/core/calibration/result.h"

namespace uwb::calibration {

// id, then per method "delay_ticks +- stderr" and the register value (T_d / 2).
std::string FormatDeviceTable(const std::vector<CalibrationResult>& results);

// pair, reference (m), samples, "No" (uncalibrated mean error, m), then per method the mean
// error after calibration (m, 4 decimals) - the paper's Table 1 - and per method its std (m).
// Pairs are the union over the results; a pair a method did not use shows "-".
std::string FormatPairTable(const std::vector<CalibrationResult>& results);

// method,id,delay_ticks,delay_ns,stderr_ticks,register
std::string DeviceCsv(const std::vector<CalibrationResult>& results);

// method,initiator,responder,reference_m,samples,mean_error_before_m,mean_error_after_m,
// std_after_m
std::string PairCsv(const std::vector<CalibrationResult>& results);

}  // namespace uwb::calibration
