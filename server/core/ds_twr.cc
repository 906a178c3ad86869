#include "server/core/ds_twr.h"

#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/core/status_macros.h"

namespace uwb {
namespace {

std::string Describe(const char* name, int64_t ticks) {
  return absl::StrFormat("%s = %d ticks (%.6g s)", name, ticks, TicksToSeconds(ticks));
}

absl::Status CheckReply(const char* name, int64_t reply, const IntervalLimits& limits) {
  if (reply < limits.min_reply_ticks || reply > limits.max_reply_ticks) {
    return absl::InvalidArgumentError(
        absl::StrCat(Describe(name, reply), " is outside the accepted reply range [",
                     limits.min_reply_ticks, ", ", limits.max_reply_ticks,
                     "] ticks; timestamps out of order or from different exchanges?"));
  }
  return absl::OkStatus();
}

absl::Status CheckRound(const char* round_name, int64_t round, const char* reply_name,
                        int64_t reply, const IntervalLimits& limits) {
  const double drift_allowance = limits.max_relative_drift_ppm * 1e-6 * static_cast<double>(reply);
  const double excess = static_cast<double>(round - reply);
  if (excess < -drift_allowance) {
    return absl::InvalidArgumentError(
        absl::StrCat(Describe(round_name, round), " is shorter than ", Describe(reply_name, reply),
                     "; a round must exceed its reply (allowing ", limits.max_relative_drift_ppm,
                     " ppm of clock drift)"));
  }
  const double max_excess = 2.0 * MetersToTicks(limits.max_range_m) +
                            static_cast<double>(limits.max_pair_delay_ticks) + drift_allowance;
  if (excess > max_excess) {
    return absl::InvalidArgumentError(absl::StrCat(
        Describe(round_name, round), " exceeds ", Describe(reply_name, reply), " by ",
        static_cast<int64_t>(excess), " ticks; at most ", static_cast<int64_t>(max_excess),
        " is plausible (range <= ", limits.max_range_m,
        " m, pair delay <= ", limits.max_pair_delay_ticks, " ticks)"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateIntervals(const DsTwrIntervals& i, const IntervalLimits& limits) {
  UWB_RETURN_IF_ERROR(CheckReply("reply1", i.reply1, limits));
  UWB_RETURN_IF_ERROR(CheckReply("reply2", i.reply2, limits));
  if (absl::Status s = CheckRound("round1", i.round1, "reply1", i.reply1, limits); !s.ok()) {
    return s;
  }
  return CheckRound("round2", i.round2, "reply2", i.reply2, limits);
}

}  // namespace uwb
