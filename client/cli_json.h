// The JSON the command-line tools print and read: protobuf messages as one compact line each
// (NDJSON for streams), field names as in the .proto, enums in the CLI's own words ("anchor",
// "succeeded", "outside_site" for DEVICE_ROLE_ANCHOR, JOB_STATUS_SUCCEEDED,
// FIX_QUALITY_OUTSIDE_SITE) and a job's `parameters` (JSON held in a string field) as an object.
// 64-bit integers are strings, as in protobuf's JSON mapping (a double would round ns times).
// Pure functions; thread-safe.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"

namespace uwb::client {

// One line, no trailing newline. Every scalar field is printed (defaults too), unset messages
// and unset `optional` fields are left out.
std::string ToCliJson(const google::protobuf::Message& message);

// The inverse of ToCliJson; also takes protobuf's own JSON (enum names in full, `parameters` as
// a string). Unknown fields are ignored. INVALID_ARGUMENT with protobuf's reason otherwise.
absl::Status FromCliJson(const std::string& text, google::protobuf::Message* message);

// The CLI's word for an enum value: its name without the enum's prefix, lower case
// (DEVICE_ROLE_ANCHOR -> "anchor"; SERVING -> "serving").
std::string CliEnumWord(const google::protobuf::EnumValueDescriptor& value);

// An enum value from the CLI's word or the full name (case-insensitive), or nullptr.
const google::protobuf::EnumValueDescriptor* ParseCliEnum(const google::protobuf::EnumDescriptor& e,
                                                          const std::string& text);

// A JSON string literal, quotes included.
std::string JsonQuote(const std::string& text);

}  // namespace uwb::client
