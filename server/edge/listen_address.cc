#include "server/edge/listen_address.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace uwb::edge {
namespace {

absl::Status Refuse(const std::string& text, const std::string& why) {
  return absl::InvalidArgumentError(absl::StrCat(
      "--listen '", text, "' is not accepted: ", why,
      "; expected host:port with port 0..65535 (0 picks a free port), e.g. 127.0.0.1:50051, "
      "localhost:50051, [::1]:50051 or 0.0.0.0:50051"));
}

// A host name: letters, digits, '-', '.', '_'. Rejects stray characters that gRPC's resolver
// would otherwise interpret (a '/', a second ':', a space).
bool IsHostName(const std::string& host) {
  for (char c : host) {
    if (!absl::ascii_isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '.' && c != '_') {
      return false;
    }
  }
  return true;
}

}  // namespace

std::string ListenAddress::ToString() const {
  return ipv6 ? absl::StrCat("[", host, "]:", port) : absl::StrCat(host, ":", port);
}

bool ListenAddress::IsLoopback() const {
  if (absl::AsciiStrToLower(host) == "localhost") return true;
  in_addr v4{};
  if (!ipv6 && inet_pton(AF_INET, host.c_str(), &v4) == 1) {
    return (ntohl(v4.s_addr) >> 24) == 127;
  }
  in6_addr v6{};
  if (ipv6 && inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    if (IN6_IS_ADDR_LOOPBACK(&v6)) return true;
    return IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127;
  }
  return false;
}

absl::StatusOr<ListenAddress> ParseListenAddress(const std::string& text) {
  ListenAddress a;
  std::string port_text;
  if (!text.empty() && text.front() == '[') {
    const size_t close = text.find(']');
    if (close == std::string::npos) return Refuse(text, "the IPv6 address has no closing ']'");
    a.host = text.substr(1, close - 1);
    a.ipv6 = true;
    if (close + 1 >= text.size() || text[close + 1] != ':') {
      return Refuse(text, "no ':port' after the IPv6 address");
    }
    port_text = text.substr(close + 2);
    in6_addr ignored{};
    if (inet_pton(AF_INET6, a.host.c_str(), &ignored) != 1) {
      return Refuse(text, absl::StrCat("'", a.host, "' is not an IPv6 address"));
    }
  } else {
    const size_t colon = text.rfind(':');
    if (colon == std::string::npos) return Refuse(text, "no ':port'");
    a.host = text.substr(0, colon);
    port_text = text.substr(colon + 1);
    if (a.host.empty()) return Refuse(text, "the host is empty (0.0.0.0 means every interface)");
    if (a.host.find(':') != std::string::npos) {
      return Refuse(text, "an IPv6 address needs brackets");
    }
    if (!IsHostName(a.host)) {
      return Refuse(text, absl::StrCat("'", a.host, "' is not an IPv4 address or a host name"));
    }
  }
  if (port_text.empty()) return Refuse(text, "the port is empty");
  // Digits only: SimpleAtoi would take "+80" and " 80".
  for (char c : port_text) {
    if (!absl::ascii_isdigit(static_cast<unsigned char>(c))) {
      return Refuse(text, absl::StrCat("port '", port_text, "' is not a number"));
    }
  }
  int64_t port = 0;
  if (port_text.size() > 5 || !absl::SimpleAtoi(port_text, &port) || port > 65535) {
    return Refuse(text, absl::StrCat("port ", port_text, " is out of range"));
  }
  a.port = static_cast<int>(port);
  return a;
}

std::string WhyCannotBind(const ListenAddress& address) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE;
  addrinfo* found = nullptr;
  const std::string port = std::to_string(address.port);
  if (const int e = getaddrinfo(address.host.c_str(), port.c_str(), &hints, &found); e != 0) {
    return absl::StrCat("host '", address.host, "' does not resolve (", gai_strerror(e), ")");
  }
  std::string why;
  for (const addrinfo* a = found; a != nullptr && why.empty(); a = a->ai_next) {
    const int fd = socket(a->ai_family, a->ai_socktype, a->ai_protocol);
    if (fd < 0) continue;
    const int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    if (bind(fd, a->ai_addr, a->ai_addrlen) != 0) {
      const int e = errno;
      why = e == EADDRINUSE
                ? absl::StrCat("address already in use: another process listens on port ",
                               address.port,
                               " (another uwb-server?); stop it or choose a free "
                               "port")
                : absl::StrCat(std::strerror(e), " (errno ", e, ")");
    }
    close(fd);
  }
  freeaddrinfo(found);
  return why;
}

}  // namespace uwb::edge
