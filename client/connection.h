// How clients reach a uwb-server: a channel (plaintext, or TLS with a CA file) and the bearer
// token that goes with every call. Thread-safe.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/channel.h"
#include "grpcpp/client_context.h"

namespace uwb::client {

struct Connection {
  std::string server = "127.0.0.1:50051";  // host:port
  std::string token;                       // bearer token; empty sends none
  std::string tls_ca_path;                 // PEM CA bundle; set -> TLS
  std::string tls_server_name;             // overrides the name checked in the certificate
};

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const Connection& connection);

// A bearer token kept in a file (--token-file: out of shell history and `ps`): the file's one
// word, blanks around it ignored. INVALID_ARGUMENT naming the file when it cannot be read or
// does not hold exactly one word; `warning` says when group or others may read it.
absl::StatusOr<std::string> ReadTokenFile(const std::string& path, std::string* warning);

// OK if `token` holds only printable ASCII without blanks (0x21-0x7E), the bytes a call's
// metadata can carry (gRPC aborts the process on others); otherwise INVALID_ARGUMENT naming
// `source` (the flag) and the first other byte in hex, never the token.
absl::Status CheckTokenBytes(const std::string& token, const std::string& source);

// Adds "authorization: Bearer <token>" to a call (nothing for an empty token).
void AttachToken(const Connection& connection, grpc::ClientContext& context);

}  // namespace uwb::client
