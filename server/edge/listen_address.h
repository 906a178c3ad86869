// The --listen address of uwb-server, parsed and checked before anything binds: gRPC itself
// accepts "host:70000" (wrapping the port) and "0.0.0.0:" (binding 443 everywhere), so nothing
// reaches it unchecked. Pure functions (no sockets, no DNS) except WhyCannotBind; thread-safe.
#pragma once

#include <string>

#include "absl/status/statusor.h"

namespace uwb::edge {

struct ListenAddress {
  std::string host;   // as given, without IPv6 brackets: "127.0.0.1", "::1", "localhost"
  int port = 0;       // 0..65535; 0 lets the kernel pick a free port
  bool ipv6 = false;  // given in brackets, "[::1]:50051"

  // "host:port" with brackets around IPv6, as gRPC's AddListeningPort wants it.
  std::string ToString() const;
  // Only 127.0.0.0/8, ::1 (and ::ffff:127.x.y.z) and "localhost" are loopback. Any other name
  // counts as remote: it may resolve to a public interface.
  bool IsLoopback() const;
};

// Accepts "host:port" (host an IPv4 address or a name) and "[ipv6]:port"; the error names the
// flag --listen, the value and the accepted forms.
absl::StatusOr<ListenAddress> ParseListenAddress(const std::string& text);

// Why a listener could not bind `address`, in the kernel's words: listeners (gRPC, HTTP) say only
// that they could not, so the address is bound here as they do (SO_REUSEADDR) to learn whether
// it is in use, not an address of this machine, or a port below 1024. Empty when it binds now.
std::string WhyCannotBind(const ListenAddress& address);

}  // namespace uwb::edge
