// The TLS certificate and key of uwb-server, read and checked with OpenSSL before gRPC sees
// them: gRPC reports an unreadable PEM or a key that does not belong to its certificate only as
// a failure to listen, which reads like "address in use". Thread-safe (no shared state).
#pragma once

#include <string>

#include "absl/status/statusor.h"

namespace uwb::edge {

struct TlsPair {
  std::string cert_pem;  // the chain, leaf first
  std::string key_pem;
};

// Errors name the flag (--tls-cert / --tls-key), the file and what is wrong: unreadable, not a
// PEM certificate / private key (an encrypted key is refused: nobody is there to type the
// passphrase), or a key that is not the certificate's.
absl::StatusOr<TlsPair> LoadTlsPair(const std::string& cert_path, const std::string& key_path);

}  // namespace uwb::edge
