// A request whose bytes do not parse as its protobuf message is answered by gRPC itself with
// INTERNAL and an empty message — to a client, a server bug with no hint. This interceptor
// turns exactly that answer into INVALID_ARGUMENT naming the method, as for any other bad input.
// (Ingest's stream parses its own bytes and says which message was malformed.) Thread-safe.
#pragma once

#include <memory>

#include "grpcpp/support/server_interceptor.h"

namespace uwb::rpc {

// Register on the ServerBuilder (experimental().SetInterceptorCreators).
std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
MalformedRequestInterceptor();

}  // namespace uwb::rpc
