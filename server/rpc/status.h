// The one place where absl::Status becomes grpc::Status at the edge of the server (and back,
// in the client library). Codes map one to one; messages pass through. Thread-safe.
#pragma once

#include "absl/status/status.h"
#include "grpcpp/support/status.h"

namespace uwb::rpc {

grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

}  // namespace uwb::rpc
