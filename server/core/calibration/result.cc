#include "server/core/calibration/result.h"

#include "absl/strings/str_cat.h"

namespace uwb::calibration {

std::string VerdictName(VerdictLevel level) {
  switch (level) {
    case VerdictLevel::kGood:
      return "good";
    case VerdictLevel::kSuspect:
      return "suspect";
    case VerdictLevel::kBad:
      return "bad";
    case VerdictLevel::kNotAssessed:
      return "not assessed";
  }
  return "unknown";
}

absl::StatusOr<VerdictLevel> ParseVerdictLevel(const std::string& name) {
  for (VerdictLevel v : {VerdictLevel::kGood, VerdictLevel::kSuspect, VerdictLevel::kBad}) {
    if (VerdictName(v) == name) return v;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("verdict = '", name, "' is not accepted; expected good, suspect or bad"));
}

}  // namespace uwb::calibration
