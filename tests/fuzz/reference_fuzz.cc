// The calibration reference: the `--reference` spec language and the pairs CSV text. Input: a
// first byte choosing the parser, then the text. Invariants: errors are INVALID_ARGUMENT in
// valid UTF-8; an accepted reference gives only finite positive distances, the same for (a, b)
// and (b, a); Describe() is valid UTF-8. Specs naming a pairs file are skipped (no file I/O).
#include <cmath>
#include <cstdint>
#include <string>

#include "server/core/calibration/reference.h"
#include "server/core/printable.h"
#include "tests/fuzz/fuzz_check.h"

namespace {

using uwb::calibration::DevicePositions;
using uwb::calibration::Reference;

void CheckError(const absl::Status& s) {
  FUZZ_CHECK(s.code() == absl::StatusCode::kInvalidArgument, "code %d: %s",
             static_cast<int>(s.code()), std::string(s.message()).c_str());
  FUZZ_CHECK(uwb::IsValidUtf8(std::string(s.message())), "message not UTF-8");
}

void CheckDistance(const Reference& r, const std::string& a, const std::string& b) {
  const std::optional<double> ab = r.DistanceM(a, b), ba = r.DistanceM(b, a);
  FUZZ_CHECK(ab.has_value() == ba.has_value() && (!ab || *ab == *ba), "asymmetric");
  if (ab) FUZZ_CHECK(std::isfinite(*ab) && *ab > 0, "distance %g", *ab);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  Reference reference;
  if (data[0] % 2 == 0) {
    if (text.find("pairs:") != std::string::npos) return 0;
    const DevicePositions positions = {{"A0", {0, 0, 0}}, {"A1", {3, 4, 0}}};
    absl::StatusOr<Reference> parsed = Reference::Parse(text, positions);
    if (!parsed.ok()) {
      CheckError(parsed.status());
      return 0;
    }
    reference = *std::move(parsed);
    CheckDistance(reference, "A0", "A1");
    CheckDistance(reference, "X", "Y");
  } else {
    const absl::Status added = reference.AddPairsCsv(text, "fuzz.csv");
    if (!added.ok()) {
      CheckError(added);
      return 0;
    }
    for (const auto& [key, distance] : reference.pairs()) {
      FUZZ_CHECK(key.first <= key.second, "key order");
      CheckDistance(reference, key.first, key.second);
    }
  }
  FUZZ_CHECK(uwb::IsValidUtf8(reference.Describe()), "Describe() not UTF-8");
  return 0;
}
