#include "server/core/calibration/dataset.h"

#include <limits>

#include "absl/strings/str_cat.h"

namespace uwb::calibration {
namespace {

// Reference distances closer than this are treated as the same (float storage is ~2 um at 30 m).
constexpr double kSameReferenceM = 1e-6;

bool FitsInt32(int64_t v) {
  return v >= std::numeric_limits<int32_t>::min() && v <= std::numeric_limits<int32_t>::max();
}

}  // namespace

double PairData::MeanReferenceM() const {
  if (reference_m.empty()) return first_reference_m;
  double sum = 0;
  for (float r : reference_m) sum += r;
  return sum / static_cast<double>(reference_m.size());
}

CalibrationDataset::CalibrationDataset(DatasetOptions options) : options_(std::move(options)) {}

int CalibrationDataset::DeviceIndex(const std::string& id) {
  if (auto it = device_index_.find(id); it != device_index_.end()) return it->second;
  device_index_.emplace(id, static_cast<int>(device_ids_.size()));
  device_ids_.push_back(id);
  return static_cast<int>(device_ids_.size()) - 1;
}

int CalibrationDataset::FindDevice(const std::string& id) const {
  auto it = device_index_.find(id);
  return it == device_index_.end() ? -1 : it->second;
}

void CalibrationDataset::Add(const std::string& initiator, const std::string& responder,
                             const DsTwrIntervals& intervals, std::optional<double> reference_m) {
  if (!reference_m.has_value()) {
    ++unreferenced_samples_;
    return;
  }
  if (initiator == responder) {
    ++invalid_samples_;
    Reject(absl::StrCat("device '", initiator, "' ranged with itself"));
    return;
  }
  Add(DeviceIndex(initiator), DeviceIndex(responder), intervals, *reference_m);
}

void CalibrationDataset::Add(int initiator, int responder, const DsTwrIntervals& intervals,
                             double reference_m) {
  const int devices = static_cast<int>(device_ids_.size());
  if (initiator < 0 || responder < 0 || initiator >= devices || responder >= devices ||
      initiator == responder) {
    ++invalid_samples_;
    Reject(absl::StrCat("device indices ", initiator, ", ", responder, " are not a pair of ",
                        devices, " registered devices"));
    return;
  }
  if (!std::isfinite(reference_m) || reference_m < 0) {
    ++invalid_samples_;
    Reject(absl::StrCat("reference distance ", reference_m, " m is not a distance"));
    return;
  }
  if (absl::Status s = ValidateIntervals(intervals, options_.limits); !s.ok()) {
    ++invalid_samples_;
    Reject(std::string(s.message()));
    return;
  }
  const int64_t a = intervals.round1 - intervals.reply1;
  const int64_t b = intervals.round2 - intervals.reply2;
  if (!FitsInt32(a) || !FitsInt32(b)) {
    ++invalid_samples_;
    Reject(absl::StrCat("round - reply excess ", a, " / ", b,
                        " ticks exceeds the compact storage range (int32)"));
    return;
  }
  PairData& pair = Pair(initiator, responder);
  if (pair.samples.empty()) {
    pair.first_reference_m = reference_m;
  } else if (!pair.reference_m.empty() ||
             std::abs(reference_m - pair.first_reference_m) > kSameReferenceM) {
    if (pair.reference_m.empty()) {
      pair.reference_m.assign(pair.samples.size(), static_cast<float>(pair.first_reference_m));
    }
    pair.reference_m.push_back(static_cast<float>(reference_m));
  }
  pair.samples.push_back({static_cast<int32_t>(a), static_cast<int32_t>(b),
                          static_cast<float>(intervals.reply1),
                          static_cast<float>(intervals.reply2)});
  ++samples_;
}

PairData& CalibrationDataset::Pair(int initiator, int responder) {
  // Feeds usually arrive grouped by pair (a database scan in pair order): check the last one
  // before hashing, and look up before inserting (emplace would allocate a node every call).
  if (last_pair_ >= 0 && pairs_[last_pair_].initiator == initiator &&
      pairs_[last_pair_].responder == responder) {
    return pairs_[last_pair_];
  }
  const uint64_t key = (static_cast<uint64_t>(initiator) << 32) | static_cast<uint32_t>(responder);
  auto it = pair_index_.find(key);
  if (it == pair_index_.end()) {
    it = pair_index_.emplace(key, static_cast<int>(pairs_.size())).first;
    pairs_.emplace_back();
    pairs_.back().initiator = initiator;
    pairs_.back().responder = responder;
  }
  last_pair_ = it->second;
  return pairs_[last_pair_];
}

void CalibrationDataset::Reject(const std::string& why) {
  if (static_cast<int>(rejection_examples_.size()) < options_.max_rejection_examples) {
    rejection_examples_.push_back(why);
  }
}

void CalibrationDataset::Shrink() {
  for (PairData& p : pairs_) {
    p.samples.shrink_to_fit();
    p.reference_m.shrink_to_fit();
  }
}

size_t CalibrationDataset::MemoryBytes() const {
  size_t bytes = pairs_.capacity() * sizeof(PairData);
  for (const PairData& p : pairs_) {
    bytes += p.samples.capacity() * sizeof(PairSample) + p.reference_m.capacity() * sizeof(float);
  }
  return bytes;
}

}  // namespace uwb::calibration
