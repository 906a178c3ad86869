// The `reference` of a calibration request checked before anything runs, by uwbctl and by the
// server alike: comma-separated `jig:<metres>` (a plain decimal number in (0, 1000]: no hex,
// exponents or units), `surveyed`, and (client only: uwbctl reads the file) `pairs:<file>`;
// each of jig and surveyed at most once, no empty parts. Pure; thread-safe.
#pragma once

#include <string>

#include "absl/status/status.h"

namespace uwb::wire {

// INVALID_ARGUMENT naming the part, the value and what is accepted.
absl::Status CheckReferenceSpec(const std::string& spec, bool allow_pairs_files);

}  // namespace uwb::wire
