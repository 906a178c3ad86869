// Checks a ranging sample before it is stored: device ids, 40-bit timestamps and plausible
// DS-TWR intervals. A problem names the field at fault and what would be accepted, so the
// gateway's operator can act on it. Pure functions; thread-safe.
#pragma once

#include <optional>
#include <string>

#include "server/core/ds_twr.h"
#include "server/core/ranging_sample.h"

namespace uwb {

inline constexpr size_t kMaxDeviceIdLength = 64;

struct SampleProblem {
  std::string field;   // e.g. "responder", "poll_tx", "reply1"
  std::string reason;  // what is wrong and what is accepted
};

// nullopt if `id` is 1-64 characters of [A-Za-z0-9_.:-] other than "." and ".."; otherwise why
// not.
std::optional<std::string> DeviceIdProblem(const std::string& id);

// nullopt if the sample may be stored.
std::optional<SampleProblem> ValidateSample(const RangingSample& sample,
                                            const IntervalLimits& limits = {});

}  // namespace uwb
