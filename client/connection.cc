#include "client/connection.h"

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "grpcpp/create_channel.h"
#include "grpcpp/security/credentials.h"

namespace uwb::client {

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const Connection& c) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  if (c.tls_ca_path.empty()) {
    return grpc::CreateCustomChannel(c.server, grpc::InsecureChannelCredentials(), args);
  }
  std::ifstream in(c.tls_ca_path);
  if (!in) {
    return absl::NotFoundError(absl::StrCat("cannot read the TLS CA file '", c.tls_ca_path, "'"));
  }
  std::stringstream pem;
  pem << in.rdbuf();
  grpc::SslCredentialsOptions options;
  options.pem_root_certs = pem.str();
  if (!c.tls_server_name.empty()) args.SetSslTargetNameOverride(c.tls_server_name);
  return grpc::CreateCustomChannel(c.server, grpc::SslCredentials(options), args);
}

void AttachToken(const Connection& c, grpc::ClientContext& context) {
  if (!c.token.empty()) context.AddMetadata("authorization", absl::StrCat("Bearer ", c.token));
}

}  // namespace uwb::client
