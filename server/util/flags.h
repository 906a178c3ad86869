// Command-line flags for the project's binaries (uwb-server, uwbctl, uwb-sim): declared up
// front with help and defaults, so an unknown flag or a bad value gets an error that names the
// flag, the value and what is accepted. Not thread-safe; parse once in main.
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

  // Accepts "--name value", "--name=value", "--bool-flag" and positional arguments.
  absl::Status Parse(const std::vector<std::string>& args);

  bool Given(const std::string& name) const;  // set on the command line
  std::string String(const std::string& name) const;
  bool Bool(const std::string& name) const;
  absl::StatusOr<int64_t> Int(const std::string& name, int64_t min, int64_t max) const;
  absl::StatusOr<double> Double(const std::string& name, double min, double max) const;
  const std::vector<std::string>& positional() const { return positional_; }

  // One line per flag: name, default and help.
  std::string Usage() const;

 private:
  const FlagSpec* Find(const std::string& name) const;

  std::vector<FlagSpec> specs_;
  std::map<std::string, std::string> values_;
  std::vector<std::string> positional_;
};

}  // namespace uwb
