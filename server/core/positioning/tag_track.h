// A tag's track across epochs for the tracking filter (SolveEpoch, epoch_fix.h), kept by its
// owner between epochs. Eigen stays out of this header: the live tracker's header includes it,
// and so do files that include <resolv.h>, whose `_res` macro breaks Eigen's headers.
// Not thread-safe (one tag, one owner).
#pragma once

#include <memory>

namespace uwb::positioning {

class TrackingFilter;  // tracking_filter.h

struct TagTrack {
  TagTrack();
  ~TagTrack();
  TagTrack(TagTrack&&) noexcept;
  TagTrack& operator=(TagTrack&&) noexcept;
  std::unique_ptr<TrackingFilter> filter;  // made at the first fix
  double range_bias_m = 0;  // an uncalibrated tag's solved range offset, at its last good fix
};

}  // namespace uwb::positioning
