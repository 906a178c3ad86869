// The CSV sample log (README "File formats"), read by `uwbctl ingest` and written by `uwb-sim`.
// Header-driven: required columns initiator,responder,poll_tx,poll_rx,resp_tx,resp_rx,final_tx,
// final_rx; optional time_ns, gateway, seq, rx_power_dbm; any order; unknown columns are
// ignored (forward compatibility). Fields may be double-quoted. A malformed line is reported
// with its line number and skipped on its own: the lines around it are still read.
// Readers and writers are not thread-safe.
#pragma once

#include <cstdint>
#include <istream>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/core/ranging_sample.h"

namespace uwb {

class SampleLogReader {
 public:
  // Reads and checks the header. `in` must outlive the reader.
  static absl::StatusOr<SampleLogReader> Create(std::istream& in);

  // The next sample; nullopt at the end of input. An error describes one malformed line
  // ("line 12: poll_tx = 'x' ..."); call Next() again to continue after it.
  absl::StatusOr<std::optional<RangingSample>> Next();

  int64_t line_number() const { return line_number_; }
  // Whether the header has this column ("seq", "time_ns", ...).
  bool HasColumn(const std::string& name) const;

 private:
  explicit SampleLogReader(std::istream& in) : in_(&in) {}

  std::istream* in_;
  int64_t line_number_ = 0;
  size_t field_count_ = 0;
  // Column index of each known field in the file, or -1 when absent.
  std::vector<int> column_of_;
};

// A whole log: the samples of every good line, and one error per bad line.
struct SampleLog {
  std::vector<RangingSample> samples;
  std::vector<absl::Status> line_errors;
};

// Fails only if the file cannot be opened or its header is unusable.
absl::StatusOr<SampleLog> ReadSampleLogFile(const std::string& path);

class SampleLogWriter {
 public:
  // Writes the header at once.
  explicit SampleLogWriter(std::ostream& out);
  void Write(const RangingSample& sample);

 private:
  std::ostream* out_;
};

absl::Status WriteSampleLogFile(const std::string& path, const std::vector<RangingSample>& samples);

}  // namespace uwb
