// The CSV sample log reader (`uwbctl ingest`): arbitrary text. Invariants: every error names its
// line in valid UTF-8 and reading continues after it; every sample read, written back by
// SampleLogWriter and read again, is the same sample (nothing the reader accepts is changed or
// lost by a round trip through the file format).
#include <cstdint>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "client/sample_log.h"
#include "server/core/printable.h"
#include "tests/fuzz/fuzz_check.h"

namespace {

std::vector<uwb::RangingSample> ReadAll(const std::string& text, bool check_errors) {
  std::istringstream in(text);
  absl::StatusOr<uwb::SampleLogReader> reader = uwb::SampleLogReader::Create(in);
  std::vector<uwb::RangingSample> samples;
  if (!reader.ok()) {
    FUZZ_CHECK(uwb::IsValidUtf8(std::string(reader.status().message())), "header error UTF-8");
    return samples;
  }
  for (int guard = 0; guard < 100000; ++guard) {
    absl::StatusOr<std::optional<uwb::RangingSample>> next = reader->Next();
    if (!next.ok()) {
      const std::string message(next.status().message());
      FUZZ_CHECK(!check_errors || uwb::IsValidUtf8(message), "line error not UTF-8");
      FUZZ_CHECK(!check_errors || message.find("line ") != std::string::npos,
                 "error names no line: %s", message.c_str());
      continue;
    }
    if (!next->has_value()) return samples;
    samples.push_back(**next);
  }
  FUZZ_CHECK(false, "reader did not reach the end of %zu bytes", text.size());
  return samples;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const std::vector<uwb::RangingSample> samples = ReadAll(text, true);
  if (samples.empty()) return 0;
  std::ostringstream out;
  {
    uwb::SampleLogWriter writer(out);
    for (const uwb::RangingSample& s : samples) writer.Write(s);
  }
  const std::vector<uwb::RangingSample> again = ReadAll(out.str(), false);
  FUZZ_CHECK(again.size() == samples.size(), "%zu samples read back as %zu", samples.size(),
             again.size());
  for (size_t k = 0; k < samples.size(); ++k) {
    FUZZ_CHECK(again[k] == samples[k], "sample %zu changed by a round trip:\n%s", k,
               out.str().c_str());
  }
  return 0;
}
