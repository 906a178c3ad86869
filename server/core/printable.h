// Text from the outside (device and gateway ids, file fields, peers) made safe to put into an
// error, an acknowledgement or a log line: always valid UTF-8 — proto3 strings must be, or strict
// clients cannot parse the message — with control characters escaped so that a '\r' or an ESC
// in an id cannot rewrite a terminal or forge a log line. Pure functions; thread-safe.
#pragma once

#include <string>
#include <string_view>

namespace uwb {

// Valid UTF-8 sequences other than control characters are kept; \n \r \t become "\n" "\r"
// "\t", other C0/C1 controls and DEL "\u{..}", and bytes that are not UTF-8 "\xNN".
std::string Printable(std::string_view text);

// The length of the UTF-8 sequence starting at text[0], or 0 if it is not a valid one.
size_t Utf8SequenceLength(std::string_view text);

bool IsValidUtf8(std::string_view text);

}  // namespace uwb
