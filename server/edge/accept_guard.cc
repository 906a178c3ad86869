#include "server/edge/accept_guard.h"

#include <errno.h>
#include <fcntl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <climits>
#include <mutex>

#if defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define UWB_ACCEPT_GUARD_OFF 1
#endif
#endif
#if defined(__SANITIZE_THREAD__)
#define UWB_ACCEPT_GUARD_OFF 1
#endif

namespace uwb::edge {
namespace {

std::atomic<int> reserve_fd{-1};
std::atomic<bool> installed{false};
std::atomic<int64_t> exhausted_total{0};
std::atomic<int64_t> shed_total{0};
std::atomic<int64_t> headroom_shed_total{0};
std::atomic<int> first_kept_fd{-1};  // gRPC's connections stay below it; -1: no share kept
std::atomic<int64_t> last_exhausted_ns{0};
std::mutex reserve_mu;  // one thread at a time frees and takes back the reserve

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

int OpenReserve() { return open("/dev/null", O_RDONLY | O_CLOEXEC); }

#ifndef UWB_ACCEPT_GUARD_OFF
// The system call itself: libc's accept4 is the one this file replaces.
int RawAccept4(int fd, sockaddr* addr, socklen_t* len, int flags) {
  return static_cast<int>(syscall(SYS_accept4, fd, addr, len, flags));
}

// `listener` has connections waiting and no descriptor is left for them: sheds them all with
// the reserve's descriptor, then takes the reserve back.
// Accepts and closes every connection waiting on `listener`. gRPC waits for the listener's
// next edge once accept4 says EAGAIN: connections left in the backlog would wait there, each
// new arrival shedding only the oldest.
void DrainBacklog(int listener) {
  for (int n = 0; n < 4096; ++n) {  // a bound: the backlog, not a busy loop
    const int conn = RawAccept4(listener, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (conn < 0) break;
    close(conn);
    shed_total.fetch_add(1, std::memory_order_relaxed);
  }
}

void ShedWaiting(int listener) {
  std::lock_guard lock(reserve_mu);
  int reserve = reserve_fd.exchange(-1);
  if (reserve >= 0) close(reserve);
  DrainBacklog(listener);
  // Another thread may have taken the freed descriptor; then the reserve is taken back at the
  // next health tick (Exhausted) that finds one free.
  reserve_fd = OpenReserve();
}
#endif

}  // namespace

bool AcceptGuard::Install() {
#ifdef UWB_ACCEPT_GUARD_OFF
  return false;
#else
  std::lock_guard lock(reserve_mu);
  if (reserve_fd.load() < 0) reserve_fd = OpenReserve();
  installed = reserve_fd.load() >= 0;
  if (const int64_t limit = OpenFilesLimit(); limit > 64) {
    const int64_t kept = std::max<int64_t>(32, limit * 3 / 8);
    first_kept_fd = static_cast<int>(std::min<int64_t>(limit - kept, INT32_MAX));
  }
  return installed;
#endif
}

bool AcceptGuard::active() { return installed.load(); }

int64_t OpenFilesLimit() {
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0) return -1;
  return static_cast<int64_t>(limit.rlim_cur);
}

AcceptGuardStats AcceptGuard::stats() {
  return {exhausted_total.load(std::memory_order_relaxed),
          shed_total.load(std::memory_order_relaxed),
          headroom_shed_total.load(std::memory_order_relaxed)};
}

bool AcceptGuard::Exhausted(std::chrono::steady_clock::duration window) {
  const int64_t last = last_exhausted_ns.load(std::memory_order_relaxed);
  if (last != 0 &&
      SteadyNowNs() - last < std::chrono::duration_cast<std::chrono::nanoseconds>(window).count()) {
    return true;
  }
  // Nobody may have tried to connect lately: whether a descriptor is free now. A reserve lost to
  // another thread while shedding is taken back here, once one is.
  const int probe = OpenReserve();
  if (probe < 0) return errno == EMFILE || errno == ENFILE;
  if (installed.load()) {
    std::lock_guard lock(reserve_mu);
    int expected = -1;
    if (reserve_fd.compare_exchange_strong(expected, probe)) return false;
  }
  close(probe);
  return false;
}

}  // namespace uwb::edge

#ifndef UWB_ACCEPT_GUARD_OFF
// The process's accept4 (see accept_guard.h). Exported from the executable by the link option
// in server/edge/CMakeLists.txt, so gRPC's calls come here.
extern "C" int accept4(int fd, sockaddr* addr, socklen_t* len, int flags) {
  const int conn = uwb::edge::RawAccept4(fd, addr, len, flags);
  if (conn >= 0) {
    const int first_kept = uwb::edge::first_kept_fd.load(std::memory_order_relaxed);
    if (first_kept < 0 || conn < first_kept || !uwb::edge::installed.load()) return conn;
    const int fl = fcntl(fd, F_GETFL);
    if (fl < 0 || (fl & O_NONBLOCK) == 0) return conn;  // a blocking caller is not gRPC's
    close(conn);  // past gRPC's share: the rest of the server keeps its descriptors
    uwb::edge::shed_total.fetch_add(1, std::memory_order_relaxed);
    uwb::edge::headroom_shed_total.fetch_add(1, std::memory_order_relaxed);
    uwb::edge::DrainBacklog(fd);
    uwb::edge::exhausted_total.fetch_add(1, std::memory_order_relaxed);
    uwb::edge::last_exhausted_ns.store(uwb::edge::SteadyNowNs(), std::memory_order_relaxed);
    errno = EAGAIN;
    return -1;
  }
  if ((errno != EMFILE && errno != ENFILE) || !uwb::edge::installed.load()) return conn;
  const int error = errno;
  // A blocking socket's caller waits in accept: shedding its backlog could block it. Only
  // non-blocking listeners (gRPC's) are guarded.
  const int fl = fcntl(fd, F_GETFL);
  if (fl < 0 || (fl & O_NONBLOCK) == 0) {
    errno = error;
    return -1;
  }
  uwb::edge::exhausted_total.fetch_add(1, std::memory_order_relaxed);
  uwb::edge::last_exhausted_ns.store(uwb::edge::SteadyNowNs(), std::memory_order_relaxed);
  uwb::edge::ShedWaiting(fd);
  errno = EAGAIN;
  return -1;
}
#endif
