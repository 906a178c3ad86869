// CalibrationDataset: the samples a calibration solves from, fed one exchange at a time (e.g.
// streamed from the database) and kept compact: 16 bytes per sample, grouped by ordered
// (initiator, responder) pair, plus 4 bytes when a pair's reference distance varies. Invalid
// intervals and samples without a reference distance are counted, not stored.
// Not thread-safe while being fed; safe to share for reading once fed (all methods are const).
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "server/core/ds_twr.h"

namespace uwb::calibration {

// One exchange: the two round-minus-reply excesses exactly, the replies to float precision
// (~1e-7 relative; the ADS-TWR estimators depend on the replies only through the weights of a
// and b, so a 2-tick reply error moves a ToF by ~1e-5 tick).
struct PairSample {
  int32_t a_ticks = 0;  // round1 - reply1
  int32_t b_ticks = 0;  // round2 - reply2
  float reply1_ticks = 0;
  float reply2_ticks = 0;

  DsTwrIntervals Intervals() const {
    const int64_t p1 = std::llround(reply1_ticks);
    const int64_t p2 = std::llround(reply2_ticks);
    return {p1 + a_ticks, p1, p2 + b_ticks, p2};
  }
};
static_assert(sizeof(PairSample) == 16);

// Every sample of one ordered pair; device indices into CalibrationDataset::device_ids().
struct PairData {
  int initiator = 0;
  int responder = 0;
  std::vector<PairSample> samples;
  double first_reference_m = 0;
  // Empty while every sample had first_reference_m; else one distance per sample.
  std::vector<float> reference_m;

  double ReferenceM(size_t k) const {
    return reference_m.empty() ? first_reference_m : static_cast<double>(reference_m[k]);
  }
  double MeanReferenceM() const;
};

struct DatasetOptions {
  IntervalLimits limits;
  // How many distinct rejection messages to keep as examples for the report.
  int max_rejection_examples = 5;
};

class CalibrationDataset {
 public:
  explicit CalibrationDataset(DatasetOptions options = {});

  // The index of a device id, registering it on first use.
  int DeviceIndex(const std::string& id);
  // -1 when the id was never added.
  int FindDevice(const std::string& id) const;

  // Adds one exchange. No reference distance: counted in unreferenced_samples() and dropped.
  // Implausible intervals (ValidateIntervals) or an initiator equal to the responder: counted
  // in invalid_samples() and dropped.
  void Add(const std::string& initiator, const std::string& responder,
           const DsTwrIntervals& intervals, std::optional<double> reference_m);
  // The same by device index (from DeviceIndex), for feeds that resolve ids once.
  void Add(int initiator, int responder, const DsTwrIntervals& intervals, double reference_m);

  // Releases the spare capacity of the per-pair vectors (call once fed).
  void Shrink();

  const std::vector<std::string>& device_ids() const { return device_ids_; }
  const std::vector<PairData>& pairs() const { return pairs_; }
  int64_t samples() const { return samples_; }
  int64_t invalid_samples() const { return invalid_samples_; }
  int64_t unreferenced_samples() const { return unreferenced_samples_; }
  const std::vector<std::string>& rejection_examples() const { return rejection_examples_; }
  // Heap bytes held by the samples (capacity, not size).
  size_t MemoryBytes() const;

 private:
  PairData& Pair(int initiator, int responder);
  void Reject(const std::string& why);

  DatasetOptions options_;
  std::vector<std::string> device_ids_;
  std::unordered_map<std::string, int> device_index_;
  std::vector<PairData> pairs_;
  std::unordered_map<uint64_t, int> pair_index_;
  int last_pair_ = -1;
  int64_t samples_ = 0;
  int64_t invalid_samples_ = 0;
  int64_t unreferenced_samples_ = 0;
  std::vector<std::string> rejection_examples_;
};

}  // namespace uwb::calibration
