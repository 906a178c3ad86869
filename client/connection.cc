#include "client/connection.h"

#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "grpcpp/create_channel.h"
#include "grpcpp/security/credentials.h"

namespace uwb::client {

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const Connection& c) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  // Reconnect quickly after a server restart (gRPC's defaults back off for up to 2 minutes);
  // the gateway stream adds its own backoff on top.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 2000);
  // Notice a server that vanished without closing (a cut cable, a frozen host) within ~40 s
  // instead of waiting on a dead TCP connection; the server permits pings this often.
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 30'000);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 10'000);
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

absl::StatusOr<std::string> ReadTokenFile(const std::string& path, std::string* warning) {
  std::ifstream in(path);
  if (!in) {
    return absl::InvalidArgumentError(absl::StrCat("--token-file: cannot read '", path, "'"));
  }
  std::stringstream text;
  text << in.rdbuf();
  const std::string token(absl::StripAsciiWhitespace(text.str()));
  // Any blank inside, \v and \f too: the server splits its token file's lines at every one, so
  // a token holding one could never be listed there (fuzz finding).
  if (token.empty() || std::any_of(token.begin(), token.end(), absl::ascii_isspace)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--token-file: '", path, "' must hold one token (blanks around it are ignored)"));
  }
  if (absl::Status bytes = CheckTokenBytes(token, absl::StrCat("--token-file '", path, "'"));
      !bytes.ok()) {
    return bytes;
  }
  struct stat st {};
  if (warning != nullptr && stat(path.c_str(), &st) == 0 && (st.st_mode & 077) != 0) {
    *warning =
        absl::StrCat("the token file '", path, "' is readable by group or others (chmod 600 it)");
  }
  return token;
}

absl::Status CheckTokenBytes(const std::string& token, const std::string& source) {
  for (size_t k = 0; k < token.size(); ++k) {
    const auto byte = static_cast<unsigned char>(token[k]);
    if (byte >= 0x21 && byte <= 0x7e) continue;
    char hex[8];
    std::snprintf(hex, sizeof hex, "0x%02X", byte);
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": the token holds the byte ", hex, " at position ", k,
                     "; tokens are printable ASCII without blanks (0x21-0x7E)"));
  }
  return absl::OkStatus();
}

void AttachToken(const Connection& c, grpc::ClientContext& context) {
  if (!c.token.empty()) context.AddMetadata("authorization", absl::StrCat("Bearer ", c.token));
}

}  // namespace uwb::client
