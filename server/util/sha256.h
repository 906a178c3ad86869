// Incremental SHA-256 (OpenSSL's EVP), for the checksum of a streamed backup that the server
// computes and the client verifies. One Sha256 belongs to one thread.
#pragma once

#include <memory>
#include <string>
#include <string_view>

namespace uwb {

class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;

  void Update(std::string_view bytes);
  // 64 lowercase hex digits of everything updated so far; call once.
  std::string HexDigest();

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace uwb
