#include "server/core/printable.h"

#include <cstdint>
#include <cstdio>

namespace uwb {
namespace {

// The code point of a valid sequence of `length` bytes.
uint32_t CodePoint(std::string_view s, size_t length) {
  const auto byte = [&](size_t k) { return static_cast<uint32_t>(static_cast<uint8_t>(s[k])); };
  if (length == 1) return byte(0);
  uint32_t cp = byte(0) & (0x7fu >> length);
  for (size_t k = 1; k < length; ++k) cp = (cp << 6) | (byte(k) & 0x3f);
  return cp;
}

}  // namespace

size_t Utf8SequenceLength(std::string_view s) {
  if (s.empty()) return 0;
  const uint8_t b0 = static_cast<uint8_t>(s[0]);
  size_t length;
  uint32_t min_cp;
  if (b0 < 0x80) return 1;
  if ((b0 & 0xe0) == 0xc0) {
    length = 2, min_cp = 0x80;
  } else if ((b0 & 0xf0) == 0xe0) {
    length = 3, min_cp = 0x800;
  } else if ((b0 & 0xf8) == 0xf0) {
    length = 4, min_cp = 0x10000;
  } else {
    return 0;
  }
  if (s.size() < length) return 0;
  for (size_t k = 1; k < length; ++k) {
    if ((static_cast<uint8_t>(s[k]) & 0xc0) != 0x80) return 0;
  }
  const uint32_t cp = CodePoint(s, length);
  // Overlong forms, UTF-16 surrogates and values past U+10FFFF are not UTF-8.
  if (cp < min_cp || (cp >= 0xd800 && cp <= 0xdfff) || cp > 0x10ffff) return 0;
  return length;
}

bool IsValidUtf8(std::string_view text) {
  for (size_t k = 0; k < text.size();) {
    const size_t length = Utf8SequenceLength(text.substr(k));
    if (length == 0) return false;
    k += length;
  }
  return true;
}

std::string Printable(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  char escape[16];
  for (size_t k = 0; k < text.size();) {
    const size_t length = Utf8SequenceLength(text.substr(k));
    if (length == 0) {
      std::snprintf(escape, sizeof escape, "\\x%02X", static_cast<uint8_t>(text[k]));
      out += escape;
      ++k;
      continue;
    }
    const uint32_t cp = CodePoint(text.substr(k), length);
    if (cp == '\n') {
      out += "\\n";
    } else if (cp == '\r') {
      out += "\\r";
    } else if (cp == '\t') {
      out += "\\t";
    } else if (cp < 0x20 || cp == 0x7f || (cp >= 0x80 && cp < 0xa0)) {
      std::snprintf(escape, sizeof escape, "\\u{%X}", cp);
      out += escape;
    } else {
      out.append(text.substr(k, length));
    }
    k += length;
  }
  return out;
}

}  // namespace uwb
