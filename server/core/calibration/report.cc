#include "server/core/calibration/report.h"

#include <cmath>
#include <map>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/core/antenna_delay.h"
#include "server/core/csv.h"

namespace uwb::calibration {
namespace {

using PairKey = std::pair<std::string, std::string>;

std::string Number(double v, int decimals) {
  if (std::isnan(v)) return "nan";
  return absl::StrFormat("%.*f", decimals, v);
}

// CSV fields: device ids are free text; quote when needed.

}  // namespace

std::string FormatDeviceTable(const std::vector<CalibrationResult>& results) {
  std::set<std::string> ids;
  std::vector<std::map<std::string, const DeviceDelay*>> by_id(results.size());
  for (size_t r = 0; r < results.size(); ++r) {
    for (const DeviceDelay& d : results[r].devices) {
      ids.insert(d.id);
      by_id[r][d.id] = &d;
    }
  }
  std::string out = absl::StrFormat("%-12s", "device");
  for (const CalibrationResult& r : results) {
    absl::StrAppend(&out, absl::StrFormat(" %26s", MethodName(r.method) + " T_d (ticks)"),
                    absl::StrFormat(" %10s", "TX_ANT_DLY"));
  }
  out += "\n";
  for (const std::string& id : ids) {
    absl::StrAppend(&out, absl::StrFormat("%-12s", id));
    for (size_t r = 0; r < results.size(); ++r) {
      auto it = by_id[r].find(id);
      if (it == by_id[r].end()) {
        absl::StrAppend(&out, absl::StrFormat(" %26s %10s", "-", "-"));
        continue;
      }
      const DeviceDelay& d = *it->second;
      const std::string se = std::isnan(d.stderr_ticks) ? "" : " +- " + Number(d.stderr_ticks, 3);
      absl::StrAppend(&out, absl::StrFormat(" %26s %10d", Number(d.delay_ticks, 3) + se,
                                            AntennaDelayRegister(d.delay_ticks)));
    }
    out += "\n";
  }
  return out;
}

std::string FormatPairTable(const std::vector<CalibrationResult>& results) {
  std::map<PairKey, const PairReport*> first;
  std::vector<std::map<PairKey, const PairReport*>> by_pair(results.size());
  for (size_t r = 0; r < results.size(); ++r) {
    for (const PairReport& p : results[r].pairs) {
      const PairKey key{p.initiator, p.responder};
      by_pair[r][key] = &p;
      first.emplace(key, &p);
    }
  }
  std::string out = absl::StrFormat("%-16s %8s %8s %10s", "pair", "ref (m)", "samples", "No (m)");
  for (const CalibrationResult& r : results) {
    absl::StrAppend(&out, absl::StrFormat(" %12s", MethodName(r.method) + " (m)"));
  }
  for (const CalibrationResult& r : results) {
    absl::StrAppend(&out, absl::StrFormat(" %12s", MethodName(r.method) + " sd"));
  }
  out += "\n";
  for (const auto& [key, row] : first) {
    absl::StrAppend(&out,
                    absl::StrFormat("%-16s %8.3f %8d %10.4f", key.first + "->" + key.second,
                                    row->reference_m, row->samples, row->mean_error_before_m));
    for (int column = 0; column < 2; ++column) {
      for (size_t r = 0; r < results.size(); ++r) {
        auto it = by_pair[r].find(key);
        if (it == by_pair[r].end()) {
          absl::StrAppend(&out, absl::StrFormat(" %12s", "-"));
        } else {
          const PairReport& p = *it->second;
          absl::StrAppend(
              &out, absl::StrFormat(" %12.4f", column == 0 ? p.mean_error_after_m : p.std_after_m));
        }
      }
    }
    out += "\n";
  }
  return out;
}

std::string DeviceCsv(const std::vector<CalibrationResult>& results) {
  std::string out = "method,id,delay_ticks,delay_ns,stderr_ticks,tx_antenna_delay_ticks\n";
  for (const CalibrationResult& r : results) {
    for (const DeviceDelay& d : r.devices) {
      absl::StrAppend(&out, MethodName(r.method), ",", QuoteCsvField(d.id), ",",
                      Number(d.delay_ticks, 4), ",", Number(d.delay_ns, 6), ",",
                      std::isnan(d.stderr_ticks) ? "" : Number(d.stderr_ticks, 4), ",",
                      AntennaDelayRegister(d.delay_ticks), "\n");
    }
  }
  return out;
}

std::string PairCsv(const std::vector<CalibrationResult>& results) {
  std::string out =
      "method,initiator,responder,reference_m,samples,mean_error_before_m,mean_error_after_m,"
      "std_after_m\n";
  for (const CalibrationResult& r : results) {
    for (const PairReport& p : r.pairs) {
      absl::StrAppend(&out, MethodName(r.method), ",", QuoteCsvField(p.initiator), ",",
                      QuoteCsvField(p.responder), ",", Number(p.reference_m, 6), ",", p.samples,
                      ",", Number(p.mean_error_before_m, 6), ",", Number(p.mean_error_after_m, 6),
                      ",", Number(p.std_after_m, 6), "\n");
    }
  }
  return out;
}

}  // namespace uwb::calibration
