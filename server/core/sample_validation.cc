#include "server/core/sample_validation.h"

#include <algorithm>
#include <cmath>
#include <string_view>

#include "absl/strings/str_cat.h"
#include "server/core/printable.h"

namespace uwb {

std::optional<std::string> DeviceIdProblem(const std::string& id) {
  // Ids are quoted through Printable: the reason goes into a proto3 string (valid UTF-8 only)
  // and into logs, and an id may hold anything a gateway sends.
  if (id.empty() || id.size() > kMaxDeviceIdLength) {
    // The first 64 bytes, never cutting a character; bytes that are not UTF-8 stay (escaped).
    size_t cut = 0;
    while (cut < id.size()) {
      const size_t step = std::max<size_t>(1, Utf8SequenceLength(std::string_view(id).substr(cut)));
      if (cut + step > kMaxDeviceIdLength) break;
      cut += step;
    }
    const std::string shown = id.substr(0, cut);
    return absl::StrCat("'", Printable(shown), id.size() > kMaxDeviceIdLength ? "...'" : "'",
                        " has ", id.size(), " bytes; 1 to ", kMaxDeviceIdLength,
                        " characters of [A-Za-z0-9_.:-] are accepted");
  }
  for (size_t k = 0; k < id.size(); ++k) {
    const char c = id[k];
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.' || c == ':' || c == '-';
    if (!ok) {
      // The whole character (all bytes of a multi-byte one), or the one byte that is not UTF-8.
      const size_t length = std::max<size_t>(1, Utf8SequenceLength(std::string_view(id).substr(k)));
      return absl::StrCat("'", Printable(id), "' contains '", Printable(id.substr(k, length)),
                          "'; accepted are letters, digits and _ . : -");
    }
  }
  // A path segment of its own in every URL (/api/v1/devices/..): no HTTP client could reach it.
  if (id == "." || id == "..") {
    return absl::StrCat("'", id, "' is not accepted: URLs cannot name it; use a letter or digit");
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
  if (s.seq && *s.seq > kMaxGatewaySeq) {
    return SampleProblem{"seq", absl::StrCat(*s.seq,
                                             " is not a gateway sequence number; accepted are 0 "
                                             "(none) to 2^62 - 1 (",
                                             kMaxGatewaySeq, ")")};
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
