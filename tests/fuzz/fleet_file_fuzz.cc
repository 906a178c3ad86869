// The fleet CSV (`uwbctl devices import`, `uwb-sim --fleet`): arbitrary text in a file.
// Invariants: an error is INVALID_ARGUMENT naming a line, in valid UTF-8; an accepted file has
// only anchors and tags with finite positions, and writing it back and reading it again gives
// the same entries.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <string>

#include "client/fleet_file.h"
#include "server/core/printable.h"
#include "tests/fuzz/fuzz_check.h"

namespace {

const std::string& Dir() {
  static const std::string dir = [] {
    char dir_template[] = "/tmp/uwb-fuzz-fleet-XXXXXX";
    return std::string(mkdtemp(dir_template));
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = Dir() + "/fleet.csv", again_path = Dir() + "/again.csv";
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  absl::StatusOr<std::vector<uwb::FleetEntry>> entries = uwb::ReadFleetFile(path);
  if (!entries.ok()) {
    const std::string message(entries.status().message());
    FUZZ_CHECK(entries.status().code() == absl::StatusCode::kInvalidArgument, "code %d: %s",
               static_cast<int>(entries.status().code()), message.c_str());
    FUZZ_CHECK(uwb::IsValidUtf8(message), "error not UTF-8");
    return 0;
  }
  for (const uwb::FleetEntry& e : *entries) {
    FUZZ_CHECK(!e.id.empty(), "empty id");
    FUZZ_CHECK(e.role == "anchor" || e.role == "tag", "role '%s'", e.role.c_str());
    if (e.position_m) {
      for (double v : *e.position_m) FUZZ_CHECK(std::isfinite(v), "position %g", v);
    }
  }
  const absl::Status written = uwb::WriteFleetFile(again_path, *entries);
  FUZZ_CHECK(written.ok(), "write: %s", written.ToString().c_str());
  absl::StatusOr<std::vector<uwb::FleetEntry>> again = uwb::ReadFleetFile(again_path);
  FUZZ_CHECK(again.ok(), "a written fleet file does not read back: %s",
             again.status().ToString().c_str());
  FUZZ_CHECK(*again == *entries, "%zu entries changed by a round trip", entries->size());
  return 0;
}
