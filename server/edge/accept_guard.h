// Keeps the gRPC listener alive when the process runs out of file descriptors.
//
// gRPC 1.51 (Debian 12's) treats an accept4() that fails with EMFILE or ENFILE as fatal to the
// listener: it logs "Failed accept4: Too many open files" and stops listening on the port for
// good, while the process goes on answering health checks (grpc/grpc#20418). A flood of
// connections could so take the server off the network until a restart.
//
// accept_guard.cc therefore defines accept4() for the whole process, ahead of libc's (the
// executable's definition wins over the shared library's for gRPC's calls). It passes every
// call through, except one that fails for want of descriptors on a non-blocking listening
// socket: then it frees a reserve descriptor kept for this, accepts every connection waiting and
// closes each at once (its client sees the connection end instead of hanging in the backlog),
// takes the reserve back and answers EAGAIN, which gRPC's listener takes as "nothing to accept
// now" and keeps listening. The server reports NOT_SERVING while this happens (Exhausted) and
// counts what it shed. Not built under ThreadSanitizer, whose own accept4 it would bypass.
//
// gRPC's connections also leave a share of the descriptors to the rest of the server (the HTTP
// listener, the database, MQTT): a gRPC connection whose descriptor is numbered at or above the
// limit less that share (three eighths, at least 32: a quarter for the HTTP listener, whose
// connections the HTTP edge bounds to it, and an eighth for the rest) is closed at once the
// same way. Descriptors are
// handed out lowest first, so such a number means every one below it is taken. Otherwise a
// flood of gRPC connections would leave no descriptor for /healthz, a dashboard or a database
// file (the HTTP listener accepts with accept(), not accept4(), and is bounded by its own
// connection limits).
#pragma once

#include <chrono>
#include <cstdint>

namespace uwb::edge {

struct AcceptGuardStats {
  int64_t exhausted_total = 0;      // accept4 calls that found no descriptor left
  int64_t shed_total = 0;           // connections accepted and closed at once for want of one
  int64_t headroom_shed_total = 0;  // of them: gRPC connections past gRPC's share (5/8)
};

class AcceptGuard {
 public:
  // Opens the reserve descriptor (once per process; later calls do nothing). False if the
  // guard is not built into this binary (sanitizer builds) or the reserve cannot be opened.
  static bool Install();
  static bool active();
  static AcceptGuardStats stats();
  // Whether an accept found no descriptor within the last `window`.
  static bool Exhausted(std::chrono::steady_clock::duration window);
};

// The process's limit of open descriptors (RLIMIT_NOFILE, soft). Not raised by the server:
// libmosquitto waits with select(), which fails on a descriptor numbered 1024 or more.
int64_t OpenFilesLimit();

}  // namespace uwb::edge
