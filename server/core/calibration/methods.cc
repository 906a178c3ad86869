#include "server/core/calibration/methods.h"

#include "absl/strings/str_cat.h"

namespace uwb::calibration {

const std::vector<MethodInfo>& MethodTable() {
  static const std::vector<MethodInfo> table = {
      {Method::kNone, "none", "no calibration: every delay 0 (the registers at 0)"},
      {Method::kRough, "rough", "DecaWave's default delay for every device (T_d = 2 x 16436)"},
      {Method::kOfficial, "official",
       "APS014 / Horvath et al.: SDS-TWR linear model, least squares over pair means"},
      {Method::kPaper, "paper",
       "Gui et al.: per pair particle swarm on eq. (9)'s L1 error, then least squares"},
      {Method::kBest, "best",
       "ours: joint robust least squares on every sample, LOS/NLOS mixture per pair"},
  };
  return table;
}

const MethodInfo& InfoOf(Method method) {
  for (const MethodInfo& info : MethodTable()) {
    if (info.method == method) return info;
  }
  return MethodTable().front();  // unreachable: every Method has a row (methods_test)
}

std::string MethodName(Method method) { return std::string(InfoOf(method).name); }

std::string MethodNameList() {
  std::string out;
  const std::vector<MethodInfo>& table = MethodTable();
  for (size_t k = 0; k < table.size(); ++k) {
    absl::StrAppend(&out, k == 0 ? "" : k + 1 == table.size() ? " or " : ", ", table[k].name);
  }
  return out;
}

absl::StatusOr<Method> ParseMethod(const std::string& name) {
  for (const MethodInfo& info : MethodTable()) {
    if (name == info.name) return info.method;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("method '", name, "' is not accepted; expected ", MethodNameList()));
}

std::vector<Method> AllMethods() {
  std::vector<Method> out;
  for (const MethodInfo& info : MethodTable()) out.push_back(info.method);
  return out;
}

}  // namespace uwb::calibration
