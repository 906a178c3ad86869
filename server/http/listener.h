// The HTTP/1.1 transport of the HTTP edge, event-driven on Boost.Beast: one network thread owns
// every connection and reads, parses and writes without blocking, so a connection costs a
// socket and a buffer, never a thread. What a hostile client can make it hold is bounded:
//   - connections: in all, and per client address (a client over its share is refused, 503); at
//     the limit in all, the connection that has waited longest for a request is closed for the
//     new one, so that slow and idle connections cannot keep a prompt client out;
//   - time: the request head (slowloris), the body (slow body), a write a reader does not take
//     (a stuck feed reader) and an idle keep-alive each have a deadline; past it the
//     connection is dropped;
//   - bytes: the head and the body (counted after chunked decoding, whatever the encoding);
//   - work: handlers run on a bounded worker pool (worker_pool.h); past its queue, 503.
// The router's Admit runs on the head alone, so a request it refuses (no token) never has its
// body read or reaches a worker. Streamed bodies (the SSE feed) each run on a thread of their
// own (the feed hub bounds how many). Start and Stop from one thread; stats() from any.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "server/http/router.h"

namespace uwb::http {

struct ListenerOptions {
  int max_connections = 512;             // open at once, in all
  int max_connections_per_client = 128;  // open at once from one address
  // From a connection's first byte (its TLS handshake, or its request line) to the end of the
  // request head; also how long a new connection may stay silent.
  std::chrono::milliseconds header_timeout{10000};
  std::chrono::milliseconds body_timeout{30000};  // from the head to the end of the body
  std::chrono::milliseconds keep_alive{5000};     // idle between two requests
  // A reply (or one piece of a streamed one) the client does not take within this is dropped
  // with its connection: a stuck feed reader frees its feed.
  std::chrono::milliseconds write_timeout{5000};
  size_t max_header_bytes = 16 * 1024;
  size_t max_body_bytes = 1 << 20;
  int workers = 8;
  size_t max_queued = 64;  // requests waiting for a worker; past it, 503 at once
  // SO_SNDBUF of every connection, bytes; 0 leaves the kernel's autotuning.
  int socket_send_buffer_bytes = 0;
};

// What the listener refused or dropped, by reason, since it started.
struct ListenerStats {
  int64_t connections_open = 0;
  int64_t connections_total = 0;  // accepted and served
  int64_t refused_connection_limit = 0;
  int64_t refused_client_limit = 0;
  int64_t dropped_header_timeout = 0;
  int64_t dropped_body_timeout = 0;
  int64_t dropped_write_timeout = 0;
  int64_t dropped_overload = 0;  // the longest waiting, closed for a new connection at the limit
  int64_t rejected_header_too_large = 0;
  int64_t rejected_body_too_large = 0;
  int64_t rejected_malformed = 0;
  int64_t rejected_busy = 0;  // every worker busy and the queue full
};

struct ListenerTls {
  std::string cert_path, key_path;  // both empty: plaintext
};

class Listener {
 public:
  // Binds host:port (0: any free port) and starts serving `router`, which must outlive Stop.
  // UNAVAILABLE when it cannot bind, INVALID_ARGUMENT when OpenSSL refuses the TLS files.
  static absl::StatusOr<std::unique_ptr<Listener>> Start(const std::string& host, int port,
                                                         const ListenerTls& tls,
                                                         const Router& router,
                                                         const ListenerOptions& options);
  ~Listener();

  int port() const;
  ListenerStats stats() const;
  // Closes every connection and waits for running handlers and streamed bodies (a streamed
  // body's producer must return soon: the feed hub is stopped first). Idempotent.
  void Stop();

  struct State;  // Asio and Beast stay out of this header

 private:
  explicit Listener(std::shared_ptr<State> state) : state_(std::move(state)) {}
  std::shared_ptr<State> state_;
};

}  // namespace uwb::http
