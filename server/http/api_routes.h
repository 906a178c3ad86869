// The REST resources of the HTTP API, each a thin translation of one gRPC method: the HTTP
// request becomes the method's request message, the call goes to the very gRPC service over the
// server's in-process channel (the Authorization header passed on as its metadata), and the
// reply or status comes back as JSON. Roles, validation, error codes and messages are therefore
// the gRPC API's own and cannot drift. Routes are listed in one table in api_routes.cc (zones:
// add theirs there). Thread-safe: stubs are.
#pragma once

#include <memory>

#include "grpcpp/channel.h"
#include "server/http/router.h"

namespace uwb::http {

// Registers every /api/v1 resource route on `server`; `channel` must outlive it.
void RegisterApiRoutes(Router& server, std::shared_ptr<grpc::Channel> channel);

}  // namespace uwb::http
