// Command-line flags for the project's binaries (uwb-server, uwbctl, uwb-sim): declared up
// front with help and defaults, so an unknown flag or a bad value gets an error that names the
// flag, the value and what is accepted. uwb-server also reads its flags from the environment
// (containers), by the one rule of ApplyEnvironment. Not thread-safe; parse once in main.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace uwb {

struct FlagSpec {
  std::string name;           // without the leading "--"
  std::string default_value;  // as it would be typed; empty means "not set"
  std::string help;
  bool is_bool = false;  // given as "--name" alone (or --name=true/false)
};

class FlagSet {
 public:
  explicit FlagSet(std::vector<FlagSpec> specs);

  // Accepts "--name value", "--name=value", "--bool-flag", -h for --help (when declared)
  // and positional arguments.
  absl::Status Parse(const std::vector<std::string>& args);

  // Then, for every flag not given on the command line, the environment variable EnvName(prefix,
  // flag) -- UWB_LISTEN for --listen with prefix "UWB_" -- from `environment` ("NAME=value"
  // entries, environ's format). Flags win; an empty variable counts as unset; a boolean takes
  // true or false. Variables with the prefix that name no flag (and --help's) are not errors,
  // they come back in `unknown` so the caller can warn: a typo must not stop a container.
  absl::Status ApplyEnvironment(const std::string& prefix,
                                const std::vector<std::string>& environment,
                                std::vector<std::string>* unknown);
  static std::string EnvName(const std::string& prefix, const std::string& flag);
  static std::vector<std::string> ProcessEnvironment();  // this process's environ

  bool Given(const std::string& name) const;  // set on the command line or in the environment
  // How the value was given, for messages: "--name", or "UWB_NAME" when it came from there.
  std::string Origin(const std::string& name) const;
  std::string String(const std::string& name) const;
  bool Bool(const std::string& name) const;
  absl::StatusOr<int64_t> Int(const std::string& name, int64_t min, int64_t max) const;
  absl::StatusOr<double> Double(const std::string& name, double min, double max) const;
  const std::vector<std::string>& positional() const { return positional_; }

  // One line per flag: name, default and help; with `env_prefix`, each flag's variable too.
  std::string Usage(const std::string& env_prefix = "") const;

 private:
  const FlagSpec* Find(const std::string& name) const;

  std::vector<FlagSpec> specs_;
  absl::Status Set(const FlagSpec& spec, const std::string& origin, std::string value);

  std::map<std::string, std::string> values_;
  std::map<std::string, std::string> env_origin_;  // flag -> the variable that set it
  std::vector<std::string> positional_;
};

// "uwbctl 0.1.0 (git 1a2b3c4)": what --version prints; the revision is the checkout's at
// CMake configure time ("unknown" outside git, "-dirty" with local changes).
std::string VersionText(const std::string& binary);

}  // namespace uwb
