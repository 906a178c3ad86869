// The calibration engine's entry point: solve every device's total antenna delay T_d (ticks of
// its own clock) from a CalibrationDataset with one of five methods, and report per device and
// per pair (the paper's Table 1: mean range error before and after, through eq. (9)).
// Calibrate() is pure and reentrant: it reads the dataset and writes only its result; the
// progress callback runs on the calling thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/core/calibration/dataset.h"
#include "server/core/calibration/pso.h"
#include "server/core/calibration/result.h"
#include "server/core/calibration/verdict.h"
#include "server/core/dw1000_time.h"

namespace uwb::calibration {

// The robust joint solver of `best`.
struct RobustParams {
  // kMixture (default): per pair a LOS Gaussian plus a positive NLOS component (uniform excess
  // path convolved with the same noise), fitted jointly by EM; see mixture_method.cc.
  // kMEstimator: the earlier symmetric Cauchy/Huber IRLS with per-pair MAD scales; `loss` and
  // `tuning` apply to it only. Kept for comparison (calibration_eval --model mestimator).
  enum class Model { kMixture, kMEstimator };
  Model model = Model::kMixture;
  enum class Loss { kCauchy, kHuber };
  Loss loss = Loss::kCauchy;
  // Tuning constant in units of the pair's robust noise scale. 2.385 would give Cauchy 95%
  // efficiency on Gaussian noise; 1.5 trades a few percent of it for a 2x smaller pull from
  // one-sided NLOS outliers (see calibration_eval). For Huber, 1.345 is the usual choice.
  double tuning = 1.5;
  int max_iterations = 100;
  double tolerance_ticks = 1e-5;  // stop when no delay moves more than this
  // Per-pair scales are shrunk towards the pooled scale as if it were worth this many samples.
  double scale_prior_samples = 30;
};

struct Progress {
  std::string stage;  // e.g. "pso pairs", "irls"
  int64_t done = 0;
  int64_t total = 0;
};
using ProgressFn = std::function<void(const Progress&)>;

struct CalibrationOptions {
  double speed_of_light_mps = kSpeedOfLightAirMps;
  // Pairs with fewer usable samples are excluded and listed in CalibrationResult::excluded_pairs;
  // if that leaves a device unresolved, Calibrate fails naming the pair.
  int64_t min_samples_per_pair = 20;
  // A graph of several components that are each resolvable is refused unless this is false.
  bool require_connected = true;
  // Devices that must be solved; empty: every device of a referenced pair.
  std::vector<std::string> devices;
  PsoParams pso;        // `paper`
  RobustParams robust;  // `best`
  VerdictLimits verdict;
  int threads = 0;  // `paper`'s per-pair searches; 0: hardware concurrency
  ProgressFn progress;
  // Checked between pairs and iterations; when set, Calibrate returns CANCELLED.
  const std::atomic<bool>* cancel = nullptr;
};

// FAILED_PRECONDITION when the pair graph does not determine the delays (see observability.h),
// INVALID_ARGUMENT for bad options or unknown requested devices, CANCELLED when cancelled.
absl::StatusOr<CalibrationResult> Calibrate(const CalibrationDataset& dataset, Method method,
                                            const CalibrationOptions& options = {});

}  // namespace uwb::calibration
