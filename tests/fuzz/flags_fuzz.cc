// The command-line flags every binary parses (FlagSet): arbitrary argv and environment. Input:
// words separated by NUL bytes; a word starting with "env:" is an environment entry, the others
// are arguments. Flags of each kind as the binaries declare them (string, integer, number,
// boolean, --help). Invariants: errors are INVALID_ARGUMENT in valid UTF-8 and name the flag or
// variable; integer and number values that are accepted lie in the range asked for (and are
// finite); a boolean reads true or false; the usage text is valid UTF-8.
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "server/core/printable.h"
#include "server/util/flags.h"
#include "tests/fuzz/fuzz_check.h"

namespace {

using uwb::FlagSet;

std::vector<uwb::FlagSpec> Specs() {
  return {{"listen", "127.0.0.1:50051", "host:port"},
          {"samples", "900", "exchanges per pair"},
          {"max-streams-gateway", "256", "streams"},
          {"distance", "2", "metres"},
          {"token-file", "", "a file"},
          {"json", "", "print JSON", true},
          {"insecure-no-auth", "", "no tokens", true},
          {"help", "", "show the flags", true}};
}

void CheckError(const absl::Status& s, const std::string& must_name) {
  const std::string message(s.message());
  FUZZ_CHECK(s.code() == absl::StatusCode::kInvalidArgument, "code %d: %s",
             static_cast<int>(s.code()), message.c_str());
  FUZZ_CHECK(uwb::IsValidUtf8(message), "error not UTF-8");
  FUZZ_CHECK(message.find(must_name) != std::string::npos, "error does not name '%s': %s",
             must_name.c_str(), message.c_str());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::vector<std::string> args, environment;
  const std::string text(reinterpret_cast<const char*>(data), size);
  for (size_t start = 0; start <= text.size();) {
    size_t end = text.find('\0', start);
    if (end == std::string::npos) end = text.size();
    const std::string word = text.substr(start, end - start);
    if (word.rfind("env:", 0) == 0) {
      environment.push_back(word.substr(4));
    } else {
      args.push_back(word);
    }
    start = end + 1;
  }

  FlagSet flags(Specs());
  if (absl::Status parsed = flags.Parse(args); !parsed.ok()) {
    CheckError(parsed, "--");
    return 0;
  }
  std::vector<std::string> unknown;
  if (absl::Status applied = flags.ApplyEnvironment("UWB_", environment, &unknown); !applied.ok()) {
    CheckError(applied, "UWB_");
    return 0;
  }
  for (const std::string& variable : unknown) {
    FUZZ_CHECK(variable.rfind("UWB_", 0) == 0, "unknown variable without the prefix");
  }
  for (const char* name : {"samples", "max-streams-gateway"}) {
    for (const auto& [min, max] :
         {std::pair<int64_t, int64_t>{1, 100000}, {INT64_MIN, INT64_MAX}, {-5, -5}}) {
      absl::StatusOr<int64_t> v = flags.Int(name, min, max);
      if (v.ok()) {
        FUZZ_CHECK(*v >= min && *v <= max, "--%s: %lld outside the range", name,
                   static_cast<long long>(*v));
      } else {
        CheckError(v.status(), flags.Origin(name));
      }
    }
  }
  for (const auto& [min, max] : {std::pair<double, double>{0, 1000}, {-1e308, 1e308}}) {
    absl::StatusOr<double> v = flags.Double("distance", min, max);
    if (v.ok()) {
      FUZZ_CHECK(std::isfinite(*v) && *v >= min && *v <= max, "--distance: %g outside", *v);
    } else {
      CheckError(v.status(), flags.Origin("distance"));
    }
  }
  for (const char* name : {"json", "insecure-no-auth", "help"}) {
    const std::string value = flags.String(name);
    FUZZ_CHECK(value.empty() || value == "true" || value == "false", "--%s holds '%s'", name,
               value.c_str());
    FUZZ_CHECK(flags.Bool(name) == (value == "true"), "--%s reads wrong", name);
  }
  FUZZ_CHECK(uwb::IsValidUtf8(flags.Usage("UWB_")), "usage not UTF-8");
  return 0;
}
