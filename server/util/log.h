// Structured logs: one logfmt line per event on stderr ("ts=... level=info event=... k=v"),
// easy for people to read and for log shippers to parse. Thread-safe (lines never interleave).
#pragma once

#include <initializer_list>
#include <string>
#include <utility>

#include "absl/status/statusor.h"

namespace uwb {

enum class LogLevel { kDebug, kInfo, kWarning, kError };

struct LogField {
  LogField(const char* key, std::string value) : key(key), value(std::move(value)) {}
  LogField(const char* key, const char* value) : key(key), value(value) {}
  template <typename Number>
  LogField(const char* key, Number value) : key(key), value(std::to_string(value)) {}
  const char* key;
  std::string value;
};

void SetMinLogLevel(LogLevel level);
// "debug", "info", "warn" (or "warning") or "error"; INVALID_ARGUMENT naming them otherwise.
absl::StatusOr<LogLevel> ParseLogLevel(const std::string& text);
void Log(LogLevel level, const char* event, std::initializer_list<LogField> fields = {});

}  // namespace uwb
