// A TCP client for tests that must send exactly the bytes they mean (a slow, malformed or
// hostile HTTP client), with nothing in between to fix them up. It connects to a loopback port,
// optionally from another loopback source address (127.0.0.2 counts as another client), sends,
// and reads until the server closes or a bound passes. Header-only; one thread at a time.
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <string>

namespace uwb::test {

class RawSocket {
 public:
  // Connects to 127.0.0.1:`port` from `source` (any address of 127.0.0.0/8). connected() says
  // whether that worked; `receive_buffer_bytes` > 0 sets SO_RCVBUF before connecting (a small
  // one makes a reader that never reads stall the server's writes soon).
  explicit RawSocket(int port, const char* source = "127.0.0.1", int receive_buffer_bytes = 0) {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    if (fd_ < 0) return;
    if (receive_buffer_bytes > 0) {
      setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &receive_buffer_bytes, sizeof receive_buffer_bytes);
    }
    sockaddr_in from{};
    from.sin_family = AF_INET;
    inet_pton(AF_INET, source, &from.sin_addr);
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(static_cast<uint16_t>(port));
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(fd_, reinterpret_cast<sockaddr*>(&from), sizeof from) != 0 ||
        connect(fd_, reinterpret_cast<sockaddr*>(&to), sizeof to) != 0) {
      close(fd_);
      fd_ = -1;
    }
  }
  ~RawSocket() {
    if (fd_ >= 0) close(fd_);
  }
  RawSocket(const RawSocket&) = delete;
  RawSocket& operator=(const RawSocket&) = delete;

  bool connected() const { return fd_ >= 0; }

  // False once the server closed its side or reset the connection.
  bool Send(const std::string& bytes) {
    size_t sent = 0;
    while (fd_ >= 0 && sent < bytes.size()) {
      const ssize_t n = send(fd_, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return false;
      sent += static_cast<size_t>(n);
    }
    return fd_ >= 0;
  }

  // Reads what arrives into received() until the server closes (true) or `limit` passes
  // (false): a bound against a hang, never a timing a test relies on.
  bool ReadUntilClosed(std::chrono::milliseconds limit = std::chrono::seconds(60)) {
    const auto deadline = std::chrono::steady_clock::now() + limit;
    char buffer[16384];
    while (fd_ >= 0 && std::chrono::steady_clock::now() < deadline) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 50) <= 0) continue;
      const ssize_t n = recv(fd_, buffer, sizeof buffer, 0);
      if (n <= 0) return true;  // closed (0) or reset (< 0)
      received_.append(buffer, static_cast<size_t>(n));
    }
    return false;
  }

  // Reads until `text` has arrived (true) or the server closed or `limit` passed (false).
  bool ReadUntil(const std::string& text,
                 std::chrono::milliseconds limit = std::chrono::seconds(60)) {
    const auto deadline = std::chrono::steady_clock::now() + limit;
    char buffer[16384];
    while (fd_ >= 0 && received_.find(text) == std::string::npos &&
           std::chrono::steady_clock::now() < deadline) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 50) <= 0) continue;
      const ssize_t n = recv(fd_, buffer, sizeof buffer, 0);
      if (n <= 0) return false;
      received_.append(buffer, static_cast<size_t>(n));
    }
    return received_.find(text) != std::string::npos;
  }

  const std::string& received() const { return received_; }
  // The status code of the first reply received, or 0.
  int status() const {
    if (received_.rfind("HTTP/1.", 0) != 0 || received_.size() < 12) return 0;
    return std::stoi(received_.substr(9, 3));
  }

 private:
  int fd_ = -1;
  std::string received_;
};

}  // namespace uwb::test
