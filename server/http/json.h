// JSON at the HTTP edge: protobuf messages printed by proto/json.h (proto field names, enums by
// name, zero values included, lengths to 0.1 mm), so every route, the push feed and MQTT show the
// gRPC messages in the same shape; errors as {"code": "NOT_FOUND", "message": ...} with the gRPC
// code's name and the HTTP status that matches it. Pure functions; thread-safe.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "google/protobuf/message.h"

namespace uwb::http {

// The message as JSON (proto_json::Print).
std::string MessageJson(const google::protobuf::Message& message);

// Parses a request body into `message`; INVALID_ARGUMENT with protobuf's reason (it names the
// field) for malformed JSON or an unknown field.
absl::Status ParseMessageJson(const std::string& body, google::protobuf::Message* message);

// The HTTP status of a gRPC/Abseil code (the mapping of Google's API design guide).
int HttpStatusOf(absl::StatusCode code);

// {"code": "<CODE_NAME>", "message": "<message>"}.
std::string ErrorJson(const absl::Status& status);

// A JSON string literal (quoted, escaped) of UTF-8 text.
std::string JsonString(const std::string& text);

}  // namespace uwb::http
