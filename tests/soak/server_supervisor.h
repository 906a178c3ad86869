// The soak's uwb-server: a child process on fixed ports and one database that can be SIGKILLed
// and started again, each start ("incarnation") with its own log file. A server that exits
// without being told to is counted and started again, as a service manager would. Every child
// gets PR_SET_PDEATHSIG, so it dies with the soak. Thread-safe.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace uwb::soak {

// What /proc/<pid>/status says about a process.
struct ProcStatus {
  int64_t rss_kib = 0;
  // Of rss: the heap and stacks; file pages (the readers' mmap of the database); shared memory
  // (the same, when the database is on tmpfs).
  int64_t anon_kib = 0, file_kib = 0, shmem_kib = 0;
  int threads = 0;
};
std::optional<ProcStatus> ReadProcStatus(pid_t pid);

class ServerSupervisor {
 public:
  // `args` without the program name.
  ServerSupervisor(std::string binary, std::vector<std::string> args,
                   std::filesystem::path log_dir);
  // RLIMIT_NOFILE (soft) of every later start; 0 (the default) leaves the soak's own.
  void set_open_files_limit(int limit) { open_files_limit_ = limit; }
  ~ServerSupervisor();  // SIGKILLs a running child

  // Starts a new incarnation and waits (bounded) for its "server.started" line, retrying every
  // second while it exits at start-up (each such exit counted). False if it never started.
  bool Start(std::chrono::seconds timeout);
  // SIGKILL and reap; counted as a kill.
  void Kill();
  // SIGTERM and wait (bounded, then SIGKILL); the exit code (128 + signal when killed).
  int Stop(std::chrono::seconds timeout);
  // Reaps a child that exited by itself: counted as an unexpected exit, and started again.
  void Watch();

  pid_t pid() const;
  int incarnation() const;  // 1 for the first start
  int kills() const;
  int restarts() const;  // successful starts after the first
  int unexpected_exits() const;
  int failed_starts() const;
  std::vector<std::filesystem::path> logs() const;

 private:
  bool SpawnLocked();
  std::optional<int> ReapLocked(bool block);

  const std::string binary_;
  const std::vector<std::string> args_;
  const std::filesystem::path log_dir_;
  mutable std::mutex mu_;
  pid_t pid_ = -1;
  int incarnation_ = 0;
  int kills_ = 0;
  int unexpected_exits_ = 0;
  int failed_starts_ = 0;
  int started_ = 0;  // incarnations that logged server.started
  int open_files_limit_ = 0;
  std::vector<std::filesystem::path> logs_;
};

// The lines of the files that look like a sanitizer's report (ASan, LSan, TSan, UBSan).
std::vector<std::string> SanitizerReports(const std::vector<std::filesystem::path>& logs);

}  // namespace uwb::soak
