// The one place where absl::Status becomes grpc::Status at the edge of the server (and back,
// in the client library). Codes map one to one; messages pass through. Thread-safe.
#pragma once

#include "absl/status/status.h"
#include "grpcpp/support/status.h"

namespace uwb::wire {

// Trailing metadata of an ingest stream the server closed because no batch came for its idle
// timeout: a batch the gateway wrote meanwhile was never read, and is resent at once, not as a
// failure (ingest.proto).
inline constexpr char kStreamEndKey[] = "uwb-stream-end";
inline constexpr char kStreamEndIdle[] = "idle";

grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

}  // namespace uwb::wire
