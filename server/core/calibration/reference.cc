#include "server/core/calibration/reference.h"

#include <cmath>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "server/core/csv.h"
#include "server/core/printable.h"
#include "server/core/sample_validation.h"
#include "server/core/status_macros.h"

namespace uwb::calibration {
namespace {

std::string Clean(absl::string_view field) {
  field = absl::StripAsciiWhitespace(field);
  if (field.size() >= 2 && field.front() == '"' && field.back() == '"') {
    field = field.substr(1, field.size() - 2);
  }
  return std::string(field);
}

// A distance between two devices: a plain decimal number of metres in (0, 1000] (the ranging
// limit of ds_twr.h). Zero would be two devices in one place, and SimpleAtod alone would also
// take hex, exponents and "inf".
absl::StatusOr<double> ParseDistance(const std::string& text) {
  double v = 0;
  const bool decimal = !text.empty() && text.find_first_not_of("0123456789.") == std::string::npos;
  if (!decimal || !absl::SimpleAtod(text, &v) || !(v > 0 && v <= kMaxReferenceDistanceM)) {
    return absl::InvalidArgumentError(
        absl::StrCat("'", Printable(text),
                     "' is not accepted; expected a distance in metres, a decimal number above 0 "
                     "and at most 1000"));
  }
  return v;
}

}  // namespace

absl::Status ValidateReferenceSources(const ReferenceSources& sources) {
  if (sources.empty()) {
    return absl::InvalidArgumentError(
        "reference: give a jig distance, surveyed, or explicit pairs (a, b, distance_m)");
  }
  const auto distance_ok = [](double d) { return d > 0 && d <= kMaxReferenceDistanceM; };
  if (sources.jig_distance_m && !distance_ok(*sources.jig_distance_m)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "reference.jig_distance_m = ", *sources.jig_distance_m,
        " is not accepted; expected metres above 0 and at most ", kMaxReferenceDistanceM));
  }
  std::map<std::pair<std::string, std::string>, double> seen;
  for (size_t k = 0; k < sources.pairs.size(); ++k) {
    const PairDistance& p = sources.pairs[k];
    const std::string field = absl::StrCat("reference.pairs[", k, "]");
    for (const std::string* id : {&p.a, &p.b}) {
      if (auto problem = DeviceIdProblem(*id)) {
        return absl::InvalidArgumentError(absl::StrCat(field, ": device ", *problem));
      }
    }
    if (p.a == p.b) {
      return absl::InvalidArgumentError(absl::StrCat(field, ": a = b = '", Printable(p.a),
                                                     "' is not accepted; expected two devices"));
    }
    if (!distance_ok(p.distance_m)) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, " (", Printable(p.a), ", ", Printable(p.b), "): distance_m = ", p.distance_m,
          " is not accepted; expected metres above 0 and at most ", kMaxReferenceDistanceM));
    }
    const auto key = p.a < p.b ? std::make_pair(p.a, p.b) : std::make_pair(p.b, p.a);
    if (auto [it, inserted] = seen.emplace(key, p.distance_m);
        !inserted && it->second != p.distance_m) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": ", Printable(p.a), "-", Printable(p.b), " = ", p.distance_m,
                       " m contradicts the same pair at ", it->second, " m earlier"));
    }
  }
  return absl::OkStatus();
}

std::string DescribeSources(const ReferenceSources& sources) {
  std::vector<std::string> parts;
  if (sources.jig_distance_m) parts.push_back(absl::StrCat("jig ", *sources.jig_distance_m, " m"));
  if (sources.surveyed) parts.push_back("surveyed");
  if (!sources.pairs.empty()) {
    parts.push_back(absl::StrCat(sources.pairs.size(), " explicit pairs"));
  }
  return parts.empty() ? "no reference" : absl::StrJoin(parts, " + ");
}

absl::StatusOr<ReferenceSources> ParseReferenceSpec(const std::string& spec,
                                                    const ReadFileFn& read_file) {
  const std::string accepted =
      read_file ? "jig:<metres>, surveyed and/or pairs:<file.csv>" : "jig:<metres> and/or surveyed";
  if (absl::StripAsciiWhitespace(spec).empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("empty reference; expected ", accepted, " (comma-separated)"));
  }
  ReferenceSources sources;
  for (absl::string_view raw : absl::StrSplit(spec, ',')) {
    const std::string part = Clean(raw);
    if (absl::StartsWith(part, "jig:")) {
      absl::StatusOr<double> d = ParseDistance(part.substr(4));
      if (!d.ok()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "reference: '", Printable(part),
            "' is not accepted; the jig distance is a decimal number of metres above 0 and at "
            "most ",
            kMaxReferenceDistanceM, " (e.g. jig:2 or jig:1.5)"));
      }
      if (sources.jig_distance_m) {
        return absl::InvalidArgumentError(absl::StrCat("reference: jig given twice (",
                                                       *sources.jig_distance_m, " m and '",
                                                       Printable(part), "'); give one distance"));
      }
      sources.jig_distance_m = *d;
    } else if (part == "surveyed") {
      if (sources.surveyed) return absl::InvalidArgumentError("reference: 'surveyed' given twice");
      sources.surveyed = true;
    } else if (absl::StartsWith(part, "pairs:") && part.size() > 6 && read_file) {
      const std::string path = part.substr(6);
      UWB_ASSIGN_OR_RETURN(std::string text, read_file(path));
      UWB_ASSIGN_OR_RETURN(std::vector<PairDistance> pairs, ParsePairsCsv(text, path));
      sources.pairs.insert(sources.pairs.end(), pairs.begin(), pairs.end());
    } else if (absl::StartsWith(part, "pairs:")) {
      // The engine reads no files: whoever has the file (uwbctl) reads it for the parser.
      return absl::InvalidArgumentError(
          absl::StrCat("reference part '", Printable(part),
                       "': pairs files are read by the client and sent as pairs; here ", accepted,
                       " are accepted"));
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("reference part '", Printable(part), "' in '", Printable(spec),
                       "' is not accepted; expected ", accepted, ", comma-separated"));
    }
  }
  UWB_RETURN_IF_ERROR(ValidateReferenceSources(sources));
  return sources;
}

absl::StatusOr<Reference> Reference::From(const ReferenceSources& sources,
                                          const DevicePositions& positions) {
  UWB_RETURN_IF_ERROR(ValidateReferenceSources(sources));
  Reference ref;
  if (sources.jig_distance_m) ref.SetJig(*sources.jig_distance_m);
  if (sources.surveyed) {
    if (positions.empty()) {
      return absl::InvalidArgumentError(
          "reference 'surveyed' needs registered device positions, and none were given");
    }
    ref.SetSurveyed(positions);
  }
  for (const PairDistance& p : sources.pairs) ref.SetPair(p.a, p.b, p.distance_m);
  return ref;
}

absl::StatusOr<Reference> Reference::Parse(const std::string& spec,
                                           const DevicePositions& positions) {
  UWB_ASSIGN_OR_RETURN(ReferenceSources sources, ParseReferenceSpec(spec));
  return From(sources, positions);
}

void Reference::SetPair(const std::string& a, const std::string& b, double distance_m) {
  pairs_[Key(a, b)] = distance_m;
}

absl::StatusOr<std::vector<PairDistance>> ParsePairsCsv(const std::string& text,
                                                        const std::string& source) {
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  int col_a = -1, col_b = -1, col_d = -1;
  size_t columns = 0;
  std::map<std::pair<std::string, std::string>, std::pair<double, int>> seen;  // -> (m, line)
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const absl::string_view stripped = absl::StripAsciiWhitespace(line);
    if (stripped.empty() || stripped.front() == '#') continue;
    absl::StatusOr<std::vector<std::string>> split = SplitCsvLine(line);
    if (!split.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(Printable(source), " line ", line_no, ": ", split.status().message()));
    }
    std::vector<std::string> fields;
    for (const std::string& f : *split)
      fields.push_back(std::string(absl::StripAsciiWhitespace(f)));
    if (col_a < 0) {
      for (size_t k = 0; k < fields.size(); ++k) {
        if (fields[k] == "a") col_a = static_cast<int>(k);
        if (fields[k] == "b") col_b = static_cast<int>(k);
        if (fields[k] == "distance_m") col_d = static_cast<int>(k);
      }
      if (col_a < 0 || col_b < 0 || col_d < 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            Printable(source), " line ", line_no, ": header '", Printable(std::string(stripped)),
            "' is not accepted; expected a header naming the columns a,b,distance_m"));
      }
      columns = fields.size();
      continue;
    }
    if (fields.size() != columns) {
      return absl::InvalidArgumentError(absl::StrCat(Printable(source), " line ", line_no, ": ",
                                                     fields.size(), " fields; the header has ",
                                                     columns));
    }
    const std::string& a = fields[col_a];
    const std::string& b = fields[col_b];
    if (a.empty() || b.empty() || a == b) {
      return absl::InvalidArgumentError(absl::StrCat(
          Printable(source), " line ", line_no, ": a = '", Printable(a), "', b = '", Printable(b),
          "' is not accepted; expected two distinct "
          "device ids"));
    }
    absl::StatusOr<double> d = ParseDistance(fields[col_d]);
    if (!d.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(Printable(source), " line ", line_no,
                                                     ": distance_m = ", d.status().message()));
    }
    auto [it, inserted] = seen.emplace(a < b ? std::make_pair(a, b) : std::make_pair(b, a),
                                       std::make_pair(*d, line_no));
    if (!inserted && it->second.first != *d) {
      return absl::InvalidArgumentError(absl::StrCat(
          Printable(source), " line ", line_no, ": pair ", Printable(a), ",", Printable(b), " = ",
          *d, " m contradicts line ", it->second.second, " (", it->second.first, " m)"));
    }
  }
  if (col_a < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        Printable(source), ": no header; expected a header naming the columns a,b,distance_m"));
  }
  std::vector<PairDistance> pairs;
  for (const auto& [key, value] : seen) pairs.push_back({key.first, key.second, value.first});
  return pairs;
}

absl::Status Reference::AddPairsCsv(const std::string& text, const std::string& source) {
  UWB_ASSIGN_OR_RETURN(std::vector<PairDistance> pairs, ParsePairsCsv(text, source));
  for (const PairDistance& p : pairs) SetPair(p.a, p.b, p.distance_m);
  return absl::OkStatus();
}

std::optional<double> Reference::DistanceM(const std::string& a, const std::string& b) const {
  if (auto it = pairs_.find(Key(a, b)); it != pairs_.end()) return it->second;
  auto pa = positions_.find(a);
  auto pb = positions_.find(b);
  if (pa != positions_.end() && pb != positions_.end()) return (pa->second - pb->second).norm();
  return jig_m_;
}

std::string Reference::Describe() const {
  std::vector<std::string> parts;
  if (jig_m_) parts.push_back(absl::StrCat("jig ", *jig_m_, " m"));
  if (!positions_.empty()) parts.push_back(absl::StrCat(positions_.size(), " surveyed positions"));
  if (!pairs_.empty()) parts.push_back(absl::StrCat(pairs_.size(), " explicit pairs"));
  return parts.empty() ? "no reference" : absl::StrJoin(parts, " + ");
}

}  // namespace uwb::calibration
