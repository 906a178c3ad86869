#include "server/util/flags.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>

extern char** environ;

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/core/printable.h"
#include "server/core/status_macros.h"

namespace uwb {

FlagSet::FlagSet(std::vector<FlagSpec> specs) : specs_(std::move(specs)) {}

const FlagSpec* FlagSet::Find(const std::string& name) const {
  for (const FlagSpec& spec : specs_) {
    if (spec.name == name) return &spec;
  }
  return nullptr;
}

absl::Status FlagSet::Parse(const std::vector<std::string>& args) {
  for (size_t k = 0; k < args.size(); ++k) {
    // -h is --help (every binary has it); other single-dash words stay positional.
    const std::string& arg = args[k] == "-h" && Find("help") != nullptr ? "--help" : args[k];
    if (arg.rfind("--", 0) != 0 || arg == "--") {
      positional_.push_back(arg);
      continue;
    }
    std::string name = arg.substr(2);
    std::string value;
    bool has_value = false;
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name.resize(eq);
      has_value = true;
    }
    const FlagSpec* spec = Find(name);
    if (spec == nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat("unknown flag --", Printable(name), "; accepted flags:\n", Usage()));
    }
    if (spec->is_bool) {
      if (!has_value) value = "true";
    } else if (!has_value) {
      if (k + 1 >= args.size()) {
        return absl::InvalidArgumentError(absl::StrCat("--", name, " needs a value: ", spec->help));
      }
      value = args[++k];
    }
    UWB_RETURN_IF_ERROR(Set(*spec, "--" + name, value));
  }
  return absl::OkStatus();
}

absl::Status FlagSet::Set(const FlagSpec& spec, const std::string& origin, std::string value) {
  if (spec.is_bool && value != "true" && value != "false") {
    return absl::InvalidArgumentError(
        absl::StrCat(origin, ": '", Printable(value), "' is not a boolean; use true or false"));
  }
  values_[spec.name] = std::move(value);
  return absl::OkStatus();
}

std::string FlagSet::EnvName(const std::string& prefix, const std::string& flag) {
  std::string name = prefix;
  for (const char c : flag) {
    name += c == '-' ? '_' : static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  }
  return name;
}

std::vector<std::string> FlagSet::ProcessEnvironment() {
  std::vector<std::string> entries;
  for (char** e = environ; e != nullptr && *e != nullptr; ++e) entries.emplace_back(*e);
  return entries;
}

absl::Status FlagSet::ApplyEnvironment(const std::string& prefix,
                                       const std::vector<std::string>& environment,
                                       std::vector<std::string>* unknown) {
  std::map<std::string, const FlagSpec*> by_variable;
  for (const FlagSpec& spec : specs_) {
    if (spec.name != "help") by_variable[EnvName(prefix, spec.name)] = &spec;
  }
  for (const std::string& entry : environment) {
    if (entry.rfind(prefix, 0) != 0) continue;
    const size_t eq = entry.find('=');
    const std::string variable = entry.substr(0, eq);
    const std::string value = eq == std::string::npos ? "" : entry.substr(eq + 1);
    auto it = by_variable.find(variable);
    if (it == by_variable.end()) {
      if (unknown != nullptr) unknown->push_back(variable);
      continue;
    }
    const FlagSpec& spec = *it->second;
    if (value.empty() || values_.count(spec.name) > 0) continue;  // unset, or the flag wins
    UWB_RETURN_IF_ERROR(Set(spec, variable, value));
    env_origin_[spec.name] = variable;
  }
  return absl::OkStatus();
}

bool FlagSet::Given(const std::string& name) const { return values_.count(name) > 0; }

std::string FlagSet::Origin(const std::string& name) const {
  auto it = env_origin_.find(name);
  return it != env_origin_.end() ? it->second : "--" + name;
}

std::string FlagSet::String(const std::string& name) const {
  if (auto it = values_.find(name); it != values_.end()) return it->second;
  const FlagSpec* spec = Find(name);
  return spec ? spec->default_value : "";
}

bool FlagSet::Bool(const std::string& name) const { return String(name) == "true"; }

absl::StatusOr<int64_t> FlagSet::Int(const std::string& name, int64_t min, int64_t max) const {
  const std::string text = String(name);
  errno = 0;
  char* end = nullptr;
  const long long value = std::strtoll(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || errno == ERANGE || value < min || value > max) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: '%s' is not accepted; expected an integer in [%d, %d]", Origin(name),
                        Printable(text), min, max));
  }
  return value;
}

absl::StatusOr<double> FlagSet::Double(const std::string& name, double min, double max) const {
  const std::string text = String(name);
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(value) || value < min || value > max) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: '%s' is not accepted; expected a number in [%g, %g]", Origin(name),
                        Printable(text), min, max));
  }
  return value;
}

std::string FlagSet::Usage(const std::string& env_prefix) const {
  std::string out;
  for (const FlagSpec& spec : specs_) {
    std::string left = absl::StrCat("  --", spec.name);
    if (!spec.is_bool) absl::StrAppend(&left, " VALUE");
    absl::StrAppend(&out, absl::StrFormat("%-28s %s", left, spec.help));
    if (!spec.default_value.empty() && !spec.is_bool) {
      absl::StrAppend(&out, " (default ", spec.default_value, ")");
    }
    if (!env_prefix.empty() && spec.name != "help") {
      absl::StrAppend(&out, " [", EnvName(env_prefix, spec.name), "]");
    }
    absl::StrAppend(&out, "\n");
  }
  return out;
}

std::string VersionText(const std::string& binary) {
  return absl::StrCat(binary, " ", UWB_VERSION, " (git ", UWB_GIT_REVISION, ")");
}

}  // namespace uwb
