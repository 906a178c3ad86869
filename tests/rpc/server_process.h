// Test support: the real uwb-server binary (UWB_SERVER_BINARY) as a child process with its
// stderr in a file, for start-up refusals and log lines that only the binary shows. The
// destructor SIGKILLs and reaps it, so a failed ASSERT leaves no orphan holding a port. Not
// thread-safe.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace uwb::test {

class ServerProcess {
 public:
  // `args` without the program name; stderr (and stdout) go to `log`. `open_files_limit` > 0
  // sets the child's RLIMIT_NOFILE (soft and hard) before it starts.
  ServerProcess(const std::vector<std::string>& args, std::filesystem::path log,
                int open_files_limit = 0);
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // The exit code if the process exits within `timeout` (128 + signal if killed); nullopt if it
  // still runs.
  std::optional<int> WaitExit(std::chrono::milliseconds timeout);
  // Whether the log contains `text` within `timeout`; false at once if the process exited
  // without writing it.
  bool WaitForLog(const std::string& text, std::chrono::milliseconds timeout);
  std::string Log() const;
  // Sends `signal` and reaps; the exit code as WaitExit reports it.
  int Stop(int signal);

 private:
  std::filesystem::path log_;
  pid_t pid_ = -1;
  std::optional<int> exit_code_;
};

// The lines of `log` that contain every one of `parts`.
std::vector<std::string> LinesWith(const std::string& log, const std::vector<std::string>& parts);

// The port a listener logged it took ("event=<event>.started ... port=N": server for gRPC,
// http for HTTP), or 0 when the log has no such line yet.
int ListeningPort(const std::string& log, const char* event = "server");

}  // namespace uwb::test
