// Calibrate(): chooses the devices and pairs to solve, refuses unobservable graphs, runs the
// method, and evaluates every used pair through eq. (9) before and after.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/core/calibration/calibration.h"
#include "server/core/calibration/observability.h"
#include "server/core/calibration/problem.h"
#include "server/core/ds_twr.h"

namespace uwb::calibration {
namespace {

// Fills the per-pair rows: mean and std of c * eq9(T_dA + T_dB) - reference, and the same
// with delays 0 (raw ADS-TWR: the paper's "No" column).
void EvaluatePairs(const CalibrationProblem& problem, const Eigen::VectorXd& delay,
                   CalibrationResult& result) {
  const std::vector<std::string>& ids = problem.dataset->device_ids();
  const double m_per_tick = 1.0 / problem.ticks_per_m;
  for (const SolvePair& pair : problem.pairs) {
    const double t_ab = delay(pair.a) + delay(pair.b);
    const std::vector<PairSample>& s = pair.data->samples;
    double before = 0, after = 0, after_sq = 0;
    std::vector<double> errors(s.size());
    for (size_t k = 0; k < s.size(); ++k) {
      const DsTwrIntervals i = s[k].Intervals();
      const double tau = problem.ReferenceTofTicks(pair, k);
      before += AdsTofTicks(i) - tau;
      const double e = DelayCorrectedAdsTofTicks(i, t_ab) - tau;
      after += e;
      after_sq += e * e;
      errors[k] = e;
    }
    const size_t mid = errors.size() / 2;
    std::nth_element(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(mid),
                     errors.end());
    const double median = errors[mid];
    for (double& e : errors) e = std::abs(e - median);
    std::nth_element(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(mid),
                     errors.end());
    const double mad = errors[mid];
    const double n = static_cast<double>(s.size());
    const double mean_after = after / n;
    PairReport row;
    row.initiator = ids[pair.data->initiator];
    row.responder = ids[pair.data->responder];
    row.reference_m = pair.data->MeanReferenceM();
    row.samples = static_cast<int64_t>(s.size());
    row.mean_error_before_m = before / n * m_per_tick;
    row.mean_error_after_m = mean_after * m_per_tick;
    row.std_after_m =
        n > 1 ? std::sqrt(std::max(0.0, (after_sq - n * mean_after * mean_after) / (n - 1))) *
                    m_per_tick
              : 0.0;
    row.median_error_after_m = median * m_per_tick;
    row.robust_std_after_m = 1.482602218505602 * mad * m_per_tick;
    result.pairs.push_back(std::move(row));
  }
  std::sort(result.pairs.begin(), result.pairs.end(), [](const PairReport& x, const PairReport& y) {
    return std::tie(x.initiator, x.responder) < std::tie(y.initiator, y.responder);
  });
}

}  // namespace

absl::StatusOr<CalibrationResult> Calibrate(const CalibrationDataset& dataset, Method method,
                                            const CalibrationOptions& options) {
  if (!(options.speed_of_light_mps > 0) || options.min_samples_per_pair < 1) {
    return absl::InvalidArgumentError(
        "speed_of_light_mps must be positive and min_samples_per_pair at least 1");
  }
  const std::vector<std::string>& ids = dataset.device_ids();
  // The devices to solve (dataset index -> compact index).
  std::map<int, int> compact;
  std::vector<int> wanted;
  if (!options.devices.empty()) {
    for (const std::string& id :
         std::set<std::string>(options.devices.begin(), options.devices.end())) {
      const int index = dataset.FindDevice(id);
      if (index < 0) {
        return absl::FailedPreconditionError(absl::StrCat(
            "device '", id, "' has no valid referenced sample in the dataset: range it with two ",
            "devices that range with each other, at known distances"));
      }
      wanted.push_back(index);
    }
  } else {
    for (int k = 0; k < static_cast<int>(ids.size()); ++k) wanted.push_back(k);
  }
  std::sort(wanted.begin(), wanted.end(), [&](int x, int y) { return ids[x] < ids[y]; });
  CalibrationProblem problem;
  problem.dataset = &dataset;
  problem.options = &options;
  problem.ticks_per_m = MetersToTicks(1.0, options.speed_of_light_mps);
  for (int index : wanted) {
    compact[index] = problem.device_count();
    problem.devices.push_back(index);
  }

  CalibrationResult result;
  result.method = method;
  result.invalid_samples = dataset.invalid_samples();
  result.unreferenced_samples = dataset.unreferenced_samples();
  result.speed_of_light_mps = options.speed_of_light_mps;
  std::vector<std::string> sparse;
  std::vector<std::pair<int, int>> edges;
  for (const PairData& pair : dataset.pairs()) {
    const auto a = compact.find(pair.initiator), b = compact.find(pair.responder);
    const int64_t n = static_cast<int64_t>(pair.samples.size());
    const std::string label = absl::StrCat(ids[pair.initiator], "->", ids[pair.responder]);
    if (a == compact.end() || b == compact.end()) {
      result.excluded_pairs.push_back(
          {ids[pair.initiator], ids[pair.responder], n, "a device is not among those requested"});
    } else if (n < options.min_samples_per_pair) {
      result.excluded_pairs.push_back(
          {ids[pair.initiator], ids[pair.responder], n,
           absl::StrCat("only ", n, " samples (minimum ", options.min_samples_per_pair, ")")});
      sparse.push_back(absl::StrCat(label, " has only ", n));
    } else {
      problem.pairs.push_back({&pair, a->second, b->second});
      problem.samples += n;
      edges.emplace_back(a->second, b->second);
    }
  }
  std::sort(result.excluded_pairs.begin(), result.excluded_pairs.end(),
            [](const ExcludedPair& x, const ExcludedPair& y) {
              return std::tie(x.initiator, x.responder) < std::tie(y.initiator, y.responder);
            });
  if (problem.devices.empty() || problem.pairs.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("no pair has enough referenced samples to calibrate (", dataset.samples(),
                     " valid referenced samples, ", dataset.invalid_samples(), " invalid, ",
                     dataset.unreferenced_samples(), " without a reference distance)"));
  }
  const bool estimates = method != Method::kNone && method != Method::kRough;
  if (estimates) {
    std::vector<std::string> names;
    for (int index : problem.devices) names.push_back(ids[index]);
    const std::string hint =
        sparse.empty() ? ""
                       : absl::StrCat("excluded for too few samples: ", absl::StrJoin(sparse, ", "),
                                      "; lower the minimum of ", options.min_samples_per_pair,
                                      " or collect more");
    if (absl::Status s = CheckObservability(names, edges, options.require_connected, hint);
        !s.ok()) {
      return s;
    }
  }

  absl::StatusOr<MethodOutput> out;
  switch (method) {
    case Method::kNone:
      out = SolveNone(problem);
      break;
    case Method::kRough:
      out = SolveRough(problem);
      break;
    case Method::kOfficial:
      out = SolveOfficial(problem);
      break;
    case Method::kPaper:
      out = SolvePaper(problem);
      break;
    case Method::kBest:
      out = SolveBest(problem);
      break;
  }
  if (!out.ok()) return out.status();
  if (problem.Cancelled()) return absl::CancelledError("calibration cancelled");
  result.iterations = out->iterations;
  result.samples_used = problem.samples;
  for (int c = 0; c < problem.device_count(); ++c) {
    const double d = out->delay_ticks(c);
    result.devices.push_back(
        {ids[problem.devices[c]], d, TicksToSeconds(d) * 1e9, out->stderr_ticks(c)});
  }
  problem.Report("report", 0, 1);
  EvaluatePairs(problem, out->delay_ticks, result);
  result.verdict = AssessCalibration(result, options.verdict);
  problem.Report("report", 1, 1);
  return result;
}

}  // namespace uwb::calibration
