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
#include "server/core/calibration/verdict.h"
#include "server/core/dw1000_time.h"

namespace uwb::calibration {

enum class Method {
  kNone,      // every delay 0 (registers at 0)
  kRough,     // every delay DecaWave's default, T_d = 2 x 16436
  kOfficial,  // Horvath et al. / APS014: SDS-TWR linear model, least squares over pair means
  kPaper,     // Gui et al.: per pair PSO on the L1 objective (11) of eq. (9), then LS (14)
  kBest,      // joint robust (Cauchy IRLS) weighted least squares on every sample
};
std::string MethodName(Method method);
// "none", "rough", "official", "paper", "best".
absl::StatusOr<Method> ParseMethod(const std::string& name);
std::vector<Method> AllMethods();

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

struct DeviceDelay {
  std::string id;
  double delay_ticks = 0;   // total T_d = T_tx + T_rx, this device's clock ticks
  double delay_ns = 0;      // the same in nanoseconds
  double stderr_ticks = 0;  // NaN where the method has none (none, rough)
};

struct PairReport {
  std::string initiator;
  std::string responder;
  double reference_m = 0;  // mean over the pair's samples
  int64_t samples = 0;
  double mean_error_before_m = 0;  // eq. (9) with delays 0, minus the reference
  double mean_error_after_m = 0;   // eq. (9) with this method's T_dA + T_dB
  double std_after_m = 0;
  double median_error_after_m = 0;  // robust: NLOS moves the mean, not the median
  double robust_std_after_m = 0;    // 1.4826 x MAD of the errors after
};

struct ExcludedPair {
  std::string initiator;
  std::string responder;
  int64_t samples = 0;
  std::string reason;
};

struct CalibrationResult {
  Method method = Method::kNone;
  std::vector<DeviceDelay> devices;  // sorted by id
  std::vector<PairReport> pairs;     // sorted by (initiator, responder)
  std::vector<ExcludedPair> excluded_pairs;
  int64_t samples_used = 0;
  int64_t invalid_samples = 0;       // from the dataset
  int64_t unreferenced_samples = 0;  // from the dataset
  int iterations = 0;                // IRLS iterations (best); PSO iterations summed (paper)
  double speed_of_light_mps = 0;
  Verdict verdict;  // AssessCalibration with CalibrationOptions::verdict
};

// FAILED_PRECONDITION when the pair graph does not determine the delays (see observability.h),
// INVALID_ARGUMENT for bad options or unknown requested devices, CANCELLED when cancelled.
absl::StatusOr<CalibrationResult> Calibrate(const CalibrationDataset& dataset, Method method,
                                            const CalibrationOptions& options = {});

}  // namespace uwb::calibration
