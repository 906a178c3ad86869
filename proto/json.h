// The contract's JSON mapping, one printer for every JSON edge (the HTTP API, the push feed and
// MQTT payloads) so they cannot drift: protobuf's JSON mapping with the .proto field names, enums
// by name and zero values printed. Lengths are rounded for display first: a double field whose
// name ends in `_m` (metres) or `_mps` (metres a second) to 0.1 mm, and `dop` to 0.001 — ranges
// are good to centimetres, and the 17 digits of a full double were half of a fix's bytes on a
// feed that sends a million of them a second. gRPC carries the unrounded values. Thread-safe.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "google/protobuf/message.h"

namespace uwb::proto_json {

// `message` as JSON; INVALID_ARGUMENT only for a message JSON cannot represent (an Any without
// its type; ours have none).
absl::StatusOr<std::string> Print(const google::protobuf::Message& message);

// Rounds `message`'s lengths in place as Print does (nested messages and repeated fields too).
void RoundForDisplay(google::protobuf::Message& message);

}  // namespace uwb::proto_json
