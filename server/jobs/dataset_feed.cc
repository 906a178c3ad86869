#include "server/jobs/dataset_feed.h"

#include <optional>
#include <unordered_map>

#include "server/core/status_macros.h"

namespace uwb::jobs {

absl::StatusOr<calibration::CalibrationDataset> LoadDataset(storage::Store& store,
                                                            const calibration::Reference& reference,
                                                            const SampleSelection& selection,
                                                            const std::atomic<bool>* cancel,
                                                            const FeedProgress& progress) {
  calibration::CalibrationDataset dataset;
  storage::SampleQuery query;
  query.devices = selection.devices;
  query.from_ns = selection.from_ns;
  query.to_ns = selection.to_ns;
  query.include_timestamps = true;
  query.chunk_size = 16384;

  std::vector<int> dataset_index;  // by storage DeviceKey; -1 until first seen
  // Reference distance by unordered pair of storage keys (NaN: the reference does not know it).
  std::unordered_map<uint64_t, double> distance_by_pair;
  int64_t read = 0;
  auto on_chunk = [&](const storage::SampleChunk& chunk) -> absl::Status {
    if (cancel != nullptr && cancel->load()) return absl::CancelledError("calibration cancelled");
    const std::vector<std::string>& ids = *chunk.device_ids;
    if (dataset_index.size() < ids.size()) dataset_index.resize(ids.size(), -1);
    for (const storage::StoredSample& s : chunk.samples) {
      const DsTwrIntervals intervals = ComputeIntervals(s.timestamps);
      const uint32_t lo = static_cast<uint32_t>(std::min(s.initiator, s.responder));
      const uint32_t hi = static_cast<uint32_t>(std::max(s.initiator, s.responder));
      const uint64_t pair_key = (uint64_t{lo} << 32) | hi;
      auto [it, inserted] = distance_by_pair.try_emplace(pair_key, 0.0);
      if (inserted) {
        const std::optional<double> d = reference.DistanceM(ids[s.initiator], ids[s.responder]);
        it->second = d ? *d : std::numeric_limits<double>::quiet_NaN();
      }
      if (std::isnan(it->second)) {  // counted as unreferenced by the dataset
        dataset.Add(ids[s.initiator], ids[s.responder], intervals, std::nullopt);
        continue;
      }
      for (int key : {s.initiator, s.responder}) {
        if (dataset_index[key] < 0) dataset_index[key] = dataset.DeviceIndex(ids[key]);
      }
      dataset.Add(dataset_index[s.initiator], dataset_index[s.responder], intervals, it->second);
    }
    read += static_cast<int64_t>(chunk.samples.size());
    if (progress) progress(read);
    return absl::OkStatus();
  };
  UWB_RETURN_IF_ERROR(store.samples().ForEachSample(query, on_chunk).status());
  dataset.Shrink();
  return dataset;
}

absl::StatusOr<calibration::DevicePositions> RegisteredPositions(storage::Store& store) {
  UWB_ASSIGN_OR_RETURN(std::vector<Device> devices, store.fleet().ListDevices());
  calibration::DevicePositions positions;
  for (const Device& d : devices) {
    if (d.position) positions[d.id] = {d.position->x_m, d.position->y_m, d.position->z_m};
  }
  return positions;
}

}  // namespace uwb::jobs
