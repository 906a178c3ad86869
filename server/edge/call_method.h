// The full method name ("/uwb.v1.Fleet/ListDevices") of a running call, for logs such as failed
// authentications: the sync API's ServerContext does not expose it, so a server interceptor
// records it for the call's lifetime. Thread-safe.
#pragma once

#include <memory>
#include <string>

#include "grpcpp/server_context.h"
#include "grpcpp/support/server_interceptor.h"

namespace uwb::edge {

// Register on the ServerBuilder (experimental().SetInterceptorCreators) of every server whose
// calls MethodOf should name.
std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> MethodRecorder();

// The method of the call running on `context`; "unknown" on a server without the recorder.
std::string MethodOf(const grpc::ServerContextBase& context);

}  // namespace uwb::edge
