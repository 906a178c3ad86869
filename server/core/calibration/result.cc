#include "server/core/calibration/result.h"

#include "absl/strings/str_cat.h"

namespace uwb::calibration {

std::string MethodName(Method method) {
  switch (method) {
    case Method::kNone:
      return "none";
    case Method::kRough:
      return "rough";
    case Method::kOfficial:
      return "official";
    case Method::kPaper:
      return "paper";
    case Method::kBest:
      return "best";
  }
  return "unknown";
}

absl::StatusOr<Method> ParseMethod(const std::string& name) {
  for (Method m : AllMethods()) {
    if (MethodName(m) == name) return m;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "method '", name, "' is not accepted; expected none, rough, official, paper or best"));
}

std::vector<Method> AllMethods() {
  return {Method::kNone, Method::kRough, Method::kOfficial, Method::kPaper, Method::kBest};
}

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
