// CSV fields for the project's text files (sample logs, fleet lists, reference pairs, reports):
// one line split into fields, RFC 4180 style — double-quoted fields may hold commas and "" for a
// quote — and the inverse for writing. Pure functions; thread-safe.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace uwb {

// INVALID_ARGUMENT for an unterminated quoted field.
absl::StatusOr<std::vector<std::string>> SplitCsvLine(const std::string& line);

// The field as written to a CSV line: quoted when it holds a comma, quote or line break.
std::string QuoteCsvField(const std::string& field);

// A finite number as the shortest plain decimal (no exponent) that reads back to the same
// double: 1.2345678 stays 1.2345678 (six significant digits would move a surveyed anchor), and
// readers that accept only digits and a point (delay_ticks) read it.
std::string DecimalField(double v);

}  // namespace uwb
