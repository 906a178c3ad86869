#include "server/core/sample_validation.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace uwb {

std::optional<std::string> DeviceIdProblem(const std::string& id) {
  if (id.empty() || id.size() > kMaxDeviceIdLength) {
    return absl::StrCat("'", id.substr(0, kMaxDeviceIdLength),
                        id.size() > kMaxDeviceIdLength ? "...'" : "'", " has ", id.size(),
                        " characters; 1 to ", kMaxDeviceIdLength, " are accepted");
  }
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.' || c == ':' || c == '-';
    if (!ok) {
      return absl::StrCat("'", id, "' contains '", std::string(1, c),
                          "'; accepted are letters, digits and _ . : -");
    }
  }
  return std::nullopt;
}

std::optional<SampleProblem> ValidateSample(const RangingSample& s, const IntervalLimits& limits) {
  if (auto problem = DeviceIdProblem(s.initiator)) return SampleProblem{"initiator", *problem};
  if (auto problem = DeviceIdProblem(s.responder)) return SampleProblem{"responder", *problem};
  if (s.initiator == s.responder) {
    return SampleProblem{"responder", absl::StrCat("'", s.responder,
                                                   "' is also the initiator; a device cannot "
                                                   "range with itself")};
  }
  const struct {
    const char* name;
    uint64_t value;
  } stamps[] = {{"poll_tx", s.timestamps.poll_tx},   {"poll_rx", s.timestamps.poll_rx},
                {"resp_tx", s.timestamps.resp_tx},   {"resp_rx", s.timestamps.resp_rx},
                {"final_tx", s.timestamps.final_tx}, {"final_rx", s.timestamps.final_rx}};
  for (const auto& stamp : stamps) {
    if (!IsTimestamp(stamp.value)) {
      return SampleProblem{stamp.name, absl::StrCat(stamp.value,
                                                    " exceeds the 40-bit DW1000 counter; "
                                                    "accepted are 0 to ",
                                                    kTimestampMask)};
    }
  }
  if (s.rx_power_dbm &&
      (!std::isfinite(*s.rx_power_dbm) || *s.rx_power_dbm < -200 || *s.rx_power_dbm > 50)) {
    return SampleProblem{"rx_power_dbm", absl::StrCat(*s.rx_power_dbm,
                                                      " dBm is not plausible; accepted are "
                                                      "-200 to 50 dBm")};
  }
  const absl::Status intervals = ValidateIntervals(ComputeIntervals(s.timestamps), limits);
  if (!intervals.ok()) {
    // The message starts with the interval's name ("reply1 = ...").
    const std::string message(intervals.message());
    return SampleProblem{message.substr(0, message.find(' ')), message};
  }
  return std::nullopt;
}

}  // namespace uwb
