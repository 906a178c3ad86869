// Feeds a calibration from the store: streams the samples of a window through the chunked
// calibration scan into a CalibrationDataset, resolving each pair's reference distance once
// (not per sample) and each device key once. Bounded memory: the dataset's 16 bytes per
// sample plus one chunk. Thread-safe (each call has its own reader).
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/core/calibration/dataset.h"
#include "server/core/calibration/reference.h"
#include "storage/store.h"

namespace uwb::jobs {

struct SampleSelection {
  std::vector<std::string> devices;  // both ends in this set; empty: any
  int64_t from_ns = std::numeric_limits<int64_t>::min();
  int64_t to_ns = std::numeric_limits<int64_t>::max();
};

// Called after every chunk with the samples read so far.
using FeedProgress = std::function<void(int64_t samples_read)>;

// CANCELLED once *cancel is set (checked per chunk).
absl::StatusOr<calibration::CalibrationDataset> LoadDataset(
    storage::Store& store, const calibration::Reference& reference,
    const SampleSelection& selection, const std::atomic<bool>* cancel = nullptr,
    const FeedProgress& progress = nullptr);

// The registered positions of every device that has one (for the `surveyed` reference).
absl::StatusOr<calibration::DevicePositions> RegisteredPositions(storage::Store& store);

}  // namespace uwb::jobs
