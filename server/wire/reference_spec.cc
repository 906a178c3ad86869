#include "server/wire/reference_spec.h"

#include <cctype>
#include <cstdlib>
#include <optional>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace uwb::wire {
namespace {

constexpr double kMaxJigM = 1000;

// Digits with at most one '.', nothing else: what a person types for metres.
bool PlainDecimal(const std::string& text) {
  int dots = 0, digits = 0;
  for (char c : text) {
    if (c == '.') {
      ++dots;
    } else if (std::isdigit(static_cast<unsigned char>(c))) {
      ++digits;
    } else {
      return false;
    }
  }
  return digits > 0 && dots <= 1;
}

}  // namespace

absl::Status CheckReferenceSpec(const std::string& spec, bool allow_pairs_files) {
  const std::string accepted = allow_pairs_files ? "jig:<metres>, surveyed and/or pairs:<file.csv>"
                                                 : "jig:<metres> and/or surveyed";
  if (spec.empty()) return absl::InvalidArgumentError(absl::StrCat("reference: give ", accepted));
  std::optional<std::string> jig;
  bool surveyed = false;
  for (const std::string& part : std::vector<std::string>(absl::StrSplit(spec, ','))) {
    if (part.rfind("jig:", 0) == 0) {
      const std::string value = part.substr(4);
      if (!PlainDecimal(value) || std::strtod(value.c_str(), nullptr) <= 0 ||
          std::strtod(value.c_str(), nullptr) > kMaxJigM) {
        return absl::InvalidArgumentError(
            absl::StrCat("reference: '", part,
                         "' is not accepted; the jig distance is a decimal number of metres "
                         "above 0 and at most ",
                         kMaxJigM, " (e.g. jig:2 or jig:1.5)"));
      }
      if (jig) {
        return absl::InvalidArgumentError(absl::StrCat("reference: jig given twice ('jig:", *jig,
                                                       "' and '", part, "'); give one distance"));
      }
      jig = value;
    } else if (part == "surveyed") {
      if (surveyed) return absl::InvalidArgumentError("reference: 'surveyed' given twice");
      surveyed = true;
    } else if (allow_pairs_files && part.rfind("pairs:", 0) == 0 && part.size() > 6) {
      continue;
    } else {
      return absl::InvalidArgumentError(absl::StrCat("reference: '", part, "' in '", spec,
                                                     "' is not accepted; expected ", accepted,
                                                     ", comma-separated"));
    }
  }
  return absl::OkStatus();
}

}  // namespace uwb::wire
