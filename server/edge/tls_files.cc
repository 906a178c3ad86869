#include "server/edge/tls_files.h"

#include <openssl/err.h>
#include <openssl/pem.h>
#include <openssl/x509.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"

namespace uwb::edge {
namespace {

absl::StatusOr<std::string> ReadFile(const std::string& flag, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(
        absl::StrCat(flag, " '", path, "' cannot be read: ", std::strerror(errno)));
  }
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// The reason OpenSSL gave for the last failure, for the message; clears its error queue.
std::string OpenSslReason() {
  const unsigned long code = ERR_peek_last_error();
  ERR_clear_error();
  const char* reason = code == 0 ? nullptr : ERR_reason_error_string(code);
  return reason == nullptr ? "no PEM block found" : reason;
}

// Never prompts on the terminal for an encrypted key's passphrase: a server has nobody to ask.
int NoPassphrase(char*, int, int, void*) { return -1; }

struct BioFree {
  void operator()(BIO* b) const { BIO_free(b); }
};
struct X509Free {
  void operator()(X509* x) const { X509_free(x); }
};
struct KeyFree {
  void operator()(EVP_PKEY* k) const { EVP_PKEY_free(k); }
};

std::unique_ptr<BIO, BioFree> MemoryBio(const std::string& text) {
  return std::unique_ptr<BIO, BioFree>(BIO_new_mem_buf(text.data(), static_cast<int>(text.size())));
}

}  // namespace

absl::StatusOr<TlsPair> LoadTlsPair(const std::string& cert_path, const std::string& key_path) {
  TlsPair pair;
  UWB_ASSIGN_OR_RETURN(std::string cert_text, ReadFile("--tls-cert", cert_path));
  UWB_ASSIGN_OR_RETURN(std::string key_text, ReadFile("--tls-key", key_path));

  ERR_clear_error();
  std::unique_ptr<X509, X509Free> cert(
      PEM_read_bio_X509(MemoryBio(cert_text).get(), nullptr, NoPassphrase, nullptr));
  if (cert == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--tls-cert '", cert_path, "' is not a PEM certificate (", OpenSslReason(),
        "); expected a file starting with -----BEGIN CERTIFICATE-----, the server's first"));
  }
  std::unique_ptr<EVP_PKEY, KeyFree> key(
      PEM_read_bio_PrivateKey(MemoryBio(key_text).get(), nullptr, NoPassphrase, nullptr));
  if (key == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--tls-key '", key_path, "' is not an unencrypted PEM private key (", OpenSslReason(),
        "); expected -----BEGIN PRIVATE KEY----- (or RSA/EC PRIVATE KEY) without a passphrase"));
  }
  if (X509_check_private_key(cert.get(), key.get()) != 1) {
    ERR_clear_error();
    return absl::InvalidArgumentError(absl::StrCat(
        "--tls-key '", key_path, "' is not the key of the certificate in --tls-cert '", cert_path,
        "'; give the key the certificate was issued for (compare `openssl x509 -noout -pubkey "
        "-in CERT` with `openssl pkey -pubout -in KEY`)"));
  }
  pair.cert_pem = std::move(cert_text);
  pair.key_pem = std::move(key_text);
  return pair;
}

}  // namespace uwb::edge
