// The calibration methods, in one table: each method's name (the word of uwbctl --method, the
// store, the logs and the proto enum CALIBRATION_METHOD_<NAME>) and its one-line summary (help,
// errors, docs). Parsing, listing and error messages all come from the table.
// Adding a method: its Method value and row here, its solver file and case in calibrate.cc, the
// proto enum value (the wire maps by name; a test checks both lists agree), and its test.
// Pure; thread-safe.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace uwb::calibration {

enum class Method {
  kNone,      // every delay 0 (registers at 0)
  kRough,     // every delay DecaWave's default, T_d = 2 x 16436
  kOfficial,  // Horvath et al. / APS014: SDS-TWR linear model, least squares over pair means
  kPaper,     // Gui et al.: per pair PSO on the L1 objective (11) of eq. (9), then LS (14)
  kBest,      // joint robust weighted least squares on every sample (LOS/NLOS mixture)
};

struct MethodInfo {
  Method method;
  const char* name;
  const char* summary;
};

// Every method, in the order they are listed (the paper's baselines first).
const std::vector<MethodInfo>& MethodTable();
const MethodInfo& InfoOf(Method method);

std::string MethodName(Method method);
// INVALID_ARGUMENT naming the value and listing the names.
absl::StatusOr<Method> ParseMethod(const std::string& name);
std::vector<Method> AllMethods();
// "none, rough, official, paper or best": for errors and help.
std::string MethodNameList();

}  // namespace uwb::calibration
