#include "client/fleet_file.h"

#include <cmath>
#include <fstream>
#include <map>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "server/core/csv.h"
#include "server/core/printable.h"
#include "server/core/sample_validation.h"

namespace uwb {

absl::StatusOr<std::vector<FleetEntry>> ReadFleetFile(const std::string& path) {
  std::ifstream in(path);
  if (!in)
    return absl::NotFoundError(absl::StrCat("cannot open fleet file '", Printable(path), "'"));
  std::vector<FleetEntry> entries;
  std::map<std::string, int> column;
  size_t field_count = 0;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    auto error = [&](const std::string& what) {
      return absl::InvalidArgumentError(
          absl::StrCat(Printable(path), " line ", number, ": ", what));
    };
    absl::StatusOr<std::vector<std::string>> fields = SplitCsvLine(line);
    if (!fields.ok()) return error(std::string(fields.status().message()));
    if (column.empty()) {
      for (size_t k = 0; k < fields->size(); ++k) column[(*fields)[k]] = static_cast<int>(k);
      if (!column.count("id") || !column.count("role")) {
        return error(
            "the header must name at least the columns id and role (and optionally "
            "x_m, y_m, z_m, delay_ticks)");
      }
      field_count = fields->size();
      continue;
    }
    if (fields->size() != field_count) {
      return error(absl::StrCat(fields->size(), " fields, but the header has ", field_count));
    }
    auto get = [&](const char* name) -> std::string {
      auto it = column.find(name);
      return it == column.end() ? "" : (*fields)[it->second];
    };
    FleetEntry e{get("id"), get("role"), std::nullopt, std::nullopt};
    // The server's rule for device ids, checked here so a file fails on its own line.
    if (std::optional<std::string> problem = DeviceIdProblem(e.id)) {
      return error(absl::StrCat("id ", *problem));
    }
    if (e.role != "anchor" && e.role != "tag") {
      return error(
          absl::StrCat("role = '", Printable(e.role), "' is not accepted; expected anchor or tag"));
    }
    const std::string x = get("x_m"), y = get("y_m"), z = get("z_m");
    if (!x.empty() || !y.empty()) {
      std::array<double, 3> p = {0, 0, 0};
      const std::string* text[] = {&x, &y, &z};
      const char* names[] = {"x_m", "y_m", "z_m"};
      for (int k = 0; k < 3; ++k) {
        if (k == 2 && z.empty()) break;  // 2D sites
        if (!absl::SimpleAtod(*text[k], &p[k]) || !std::isfinite(p[k])) {
          return error(absl::StrCat(names[k], " = '", Printable(*text[k]),
                                    "' is not accepted; expected metres as a decimal number"));
        }
      }
      e.position_m = p;
    }
    if (const std::string delay = get("delay_ticks"); !delay.empty()) {
      double v = 0;
      const bool decimal = delay.find_first_not_of("0123456789.") == std::string::npos;
      if (!decimal || !absl::SimpleAtod(delay, &v) || v > 131070) {
        return error(absl::StrCat("delay_ticks = '", Printable(delay),
                                  "' is not accepted; expected the total antenna delay, 0 to "
                                  "131070 ticks"));
      }
      e.delay_ticks = v;
    }
    entries.push_back(std::move(e));
  }
  if (column.empty()) return absl::InvalidArgumentError(absl::StrCat(Printable(path), " is empty"));
  return entries;
}

absl::Status WriteFleetFile(const std::string& path, const std::vector<FleetEntry>& entries) {
  std::ofstream out(path);
  if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot write '", path, "'"));
  out << "id,role,x_m,y_m,z_m,delay_ticks\n";
  for (const FleetEntry& e : entries) {
    out << QuoteCsvField(e.id) << ',' << e.role;
    for (int k = 0; k < 3; ++k) {
      out << ',';
      if (e.position_m) out << DecimalField((*e.position_m)[k]);
    }
    out << ',';
    if (e.delay_ticks) out << DecimalField(*e.delay_ticks);
    out << '\n';
  }
  out.close();
  if (!out) return absl::DataLossError(absl::StrCat("writing '", path, "' failed"));
  return absl::OkStatus();
}

}  // namespace uwb
