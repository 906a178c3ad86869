#include "client/sample_log.h"

#include <array>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/core/csv.h"
#include "server/core/printable.h"

namespace uwb {
namespace {

// Known columns, in the order the writer emits them.
enum Column {
  kInitiator,
  kResponder,
  kPollTx,
  kPollRx,
  kRespTx,
  kRespRx,
  kFinalTx,
  kFinalRx,
  kTimeNs,
  kGateway,
  kSeq,
  kRxPowerDbm,
  kColumnCount
};
constexpr std::array<const char*, kColumnCount> kColumnNames = {
    "initiator", "responder", "poll_tx", "poll_rx", "resp_tx", "resp_rx",
    "final_tx",  "final_rx",  "time_ns", "gateway", "seq",     "rx_power_dbm"};
constexpr int kRequiredColumns = kTimeNs;  // the first eight

absl::Status FieldError(const char* column, const std::string& value, const std::string& want) {
  return absl::InvalidArgumentError(
      absl::StrCat(column, " = '", Printable(value), "' is not accepted; expected ", want));
}

absl::StatusOr<uint64_t> ParseUnsigned(const char* column, const std::string& text, uint64_t max,
                                       const std::string& want) {
  if (text.empty() || text.find_first_not_of("0123456789") != std::string::npos) {
    return FieldError(column, text, want);
  }
  errno = 0;
  const unsigned long long v = std::strtoull(text.c_str(), nullptr, 10);
  if (errno == ERANGE || v > max) return FieldError(column, text, want);
  return v;
}

absl::StatusOr<int64_t> ParseSigned(const char* column, const std::string& text) {
  const std::string want = "a decimal integer (Unix nanoseconds)";
  const size_t digits = (!text.empty() && text[0] == '-') ? 1 : 0;
  if (text.size() == digits || text.find_first_not_of("0123456789", digits) != std::string::npos) {
    return FieldError(column, text, want);
  }
  errno = 0;
  const long long v = std::strtoll(text.c_str(), nullptr, 10);
  if (errno == ERANGE) return FieldError(column, text, want);
  return v;
}

absl::StatusOr<double> ParseDouble(const char* column, const std::string& text) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(v)) {
    return FieldError(column, text, "a finite decimal number");
  }
  return v;
}

// Reads the next non-blank line, without its line ending; false at end of input.
bool ReadLine(std::istream& in, std::string& line, int64_t& line_number) {
  while (std::getline(in, line)) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") != std::string::npos) return true;
  }
  return false;
}

}  // namespace

absl::StatusOr<SampleLogReader> SampleLogReader::Create(std::istream& in) {
  SampleLogReader reader(in);
  std::string line;
  if (!ReadLine(in, line, reader.line_number_)) {
    return absl::InvalidArgumentError(
        "the sample log is empty; its first line must be a header naming the columns");
  }
  absl::StatusOr<std::vector<std::string>> header = SplitCsvLine(line);
  if (!header.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("line ", reader.line_number_, " (header): ", header.status().message()));
  }
  reader.field_count_ = header->size();
  reader.column_of_.assign(kColumnCount, -1);
  for (size_t k = 0; k < header->size(); ++k) {
    for (int c = 0; c < kColumnCount; ++c) {
      if ((*header)[k] != kColumnNames[c]) continue;
      if (reader.column_of_[c] >= 0) {
        return absl::InvalidArgumentError(absl::StrCat("line ", reader.line_number_,
                                                       " (header): column '", kColumnNames[c],
                                                       "' appears twice"));
      }
      reader.column_of_[c] = static_cast<int>(k);
    }
  }
  std::vector<std::string> missing;
  for (int c = 0; c < kRequiredColumns; ++c) {
    if (reader.column_of_[c] < 0) missing.push_back(kColumnNames[c]);
  }
  if (!missing.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "line ", reader.line_number_, " (header): missing required column(s) ",
        absl::StrJoin(missing, ", "), "; required are initiator,responder,poll_tx,poll_rx,",
        "resp_tx,resp_rx,final_tx,final_rx"));
  }
  return reader;
}

bool SampleLogReader::HasColumn(const std::string& name) const {
  for (int c = 0; c < kColumnCount; ++c) {
    if (name == kColumnNames[c]) return column_of_[c] >= 0;
  }
  return false;
}

absl::StatusOr<std::optional<RangingSample>> SampleLogReader::Next() {
  std::string line;
  if (!ReadLine(*in_, line, line_number_)) return std::optional<RangingSample>();
  auto line_error = [this](const absl::Status& s) {
    return absl::InvalidArgumentError(absl::StrCat("line ", line_number_, ": ", s.message()));
  };
  absl::StatusOr<std::vector<std::string>> fields = SplitCsvLine(line);
  if (!fields.ok()) return line_error(fields.status());
  if (fields->size() != field_count_) {
    return line_error(absl::InvalidArgumentError(
        absl::StrCat(fields->size(), " fields, but the header has ", field_count_)));
  }
  auto field = [&](int c) -> const std::string& { return (*fields)[column_of_[c]]; };
  auto has = [&](int c) { return column_of_[c] >= 0 && !field(c).empty(); };

  RangingSample s;
  s.initiator = field(kInitiator);
  s.responder = field(kResponder);
  for (int c : {kInitiator, kResponder}) {
    if (field(c).empty()) {
      return line_error(FieldError(kColumnNames[c], "", "a non-empty device id"));
    }
  }
  uint64_t* stamps[] = {&s.timestamps.poll_tx, &s.timestamps.poll_rx,  &s.timestamps.resp_tx,
                        &s.timestamps.resp_rx, &s.timestamps.final_tx, &s.timestamps.final_rx};
  for (int c = kPollTx; c <= kFinalRx; ++c) {
    absl::StatusOr<uint64_t> v = ParseUnsigned(kColumnNames[c], field(c), kTimestampMask,
                                               "a 40-bit tick count in [0, 1099511627775]");
    if (!v.ok()) return line_error(v.status());
    *stamps[c - kPollTx] = *v;
  }
  if (has(kTimeNs)) {
    absl::StatusOr<int64_t> v = ParseSigned(kColumnNames[kTimeNs], field(kTimeNs));
    if (!v.ok()) return line_error(v.status());
    s.time_ns = *v;
  }
  if (has(kGateway)) s.gateway = field(kGateway);
  if (has(kSeq)) {
    absl::StatusOr<uint64_t> v =
        ParseUnsigned(kColumnNames[kSeq], field(kSeq), UINT64_MAX, "an unsigned decimal integer");
    if (!v.ok()) return line_error(v.status());
    s.seq = *v;
  }
  if (has(kRxPowerDbm)) {
    absl::StatusOr<double> v = ParseDouble(kColumnNames[kRxPowerDbm], field(kRxPowerDbm));
    if (!v.ok()) return line_error(v.status());
    s.rx_power_dbm = *v;
  }
  return std::optional<RangingSample>(std::move(s));
}

absl::StatusOr<SampleLog> ReadSampleLogFile(const std::string& path) {
  std::ifstream in(path);
  if (!in)
    return absl::NotFoundError(absl::StrCat("cannot open sample log '", Printable(path), "'"));
  absl::StatusOr<SampleLogReader> reader = SampleLogReader::Create(in);
  if (!reader.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(Printable(path), ": ", reader.status().message()));
  }
  SampleLog log;
  while (true) {
    absl::StatusOr<std::optional<RangingSample>> next = reader->Next();
    if (!next.ok()) {
      log.line_errors.push_back(
          absl::InvalidArgumentError(absl::StrCat(Printable(path), ": ", next.status().message())));
      continue;
    }
    if (!next->has_value()) break;
    log.samples.push_back(std::move(**next));
  }
  return log;
}

SampleLogWriter::SampleLogWriter(std::ostream& out) : out_(&out) {
  *out_ << absl::StrJoin(kColumnNames, ",") << '\n';
}

void SampleLogWriter::Write(const RangingSample& s) {
  const DsTwrTimestamps& t = s.timestamps;
  *out_ << QuoteCsvField(s.initiator) << ',' << QuoteCsvField(s.responder) << ',' << t.poll_tx
        << ',' << t.poll_rx << ',' << t.resp_tx << ',' << t.resp_rx << ',' << t.final_tx << ','
        << t.final_rx << ',';
  if (s.time_ns) *out_ << *s.time_ns;
  *out_ << ',' << QuoteCsvField(s.gateway) << ',';
  if (s.seq) *out_ << *s.seq;
  *out_ << ',';
  if (s.rx_power_dbm) *out_ << DecimalField(*s.rx_power_dbm);
  *out_ << '\n';
}

absl::Status WriteSampleLogFile(const std::string& path,
                                const std::vector<RangingSample>& samples) {
  std::ofstream out(path);
  if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot write '", path, "'"));
  SampleLogWriter writer(out);
  for (const RangingSample& s : samples) writer.Write(s);
  out.close();
  if (!out) return absl::DataLossError(absl::StrCat("writing '", path, "' failed"));
  return absl::OkStatus();
}

}  // namespace uwb
