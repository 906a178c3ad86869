#include "server/util/flags.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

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
    const std::string& arg = args[k];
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
          absl::StrCat("unknown flag --", name, "; accepted flags:\n", Usage()));
    }
    if (spec->is_bool) {
      if (!has_value) value = "true";
      if (value != "true" && value != "false") {
        return absl::InvalidArgumentError(
            absl::StrCat("--", name, ": '", value, "' is not a boolean; use true or false"));
      }
    } else if (!has_value) {
      if (k + 1 >= args.size()) {
        return absl::InvalidArgumentError(absl::StrCat("--", name, " needs a value: ", spec->help));
      }
      value = args[++k];
    }
    values_[name] = value;
  }
  return absl::OkStatus();
}

bool FlagSet::Given(const std::string& name) const { return values_.count(name) > 0; }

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
    return absl::InvalidArgumentError(absl::StrFormat(
        "--%s: '%s' is not accepted; expected an integer in [%d, %d]", name, text, min, max));
  }
  return value;
}

absl::StatusOr<double> FlagSet::Double(const std::string& name, double min, double max) const {
  const std::string text = String(name);
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(value) || value < min || value > max) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--%s: '%s' is not accepted; expected a number in [%g, %g]", name, text, min, max));
  }
  return value;
}

std::string FlagSet::Usage() const {
  std::string out;
  for (const FlagSpec& spec : specs_) {
    std::string left = absl::StrCat("  --", spec.name);
    if (!spec.is_bool) absl::StrAppend(&left, " VALUE");
    absl::StrAppend(&out, absl::StrFormat("%-28s %s", left, spec.help));
    if (!spec.default_value.empty() && !spec.is_bool) {
      absl::StrAppend(&out, " (default ", spec.default_value, ")");
    }
    absl::StrAppend(&out, "\n");
  }
  return out;
}

}  // namespace uwb
