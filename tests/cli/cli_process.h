// Test support for the CLI tests: runs the real binaries (uwb-sim, uwbctl) as bounded child
// processes with their output in files, and a real uwb-server child on a free loopback port.
// Every child gets alarm() and PR_SET_PDEATHSIG before exec, so it dies even if the test is
// killed; the destructors SIGKILL and reap. Not thread-safe.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace uwb::test {

// How long a CLI run may take before the test fails it.
inline constexpr std::chrono::seconds kTimeout{60};

// A temporary folder, removed with everything in it.
class TempFolder {
 public:
  TempFolder();
  ~TempFolder();
  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

struct RunResult {
  bool timed_out = false;  // killed at the deadline
  int exit_code = -1;      // 128 + signal when killed by one
  std::string out, err;
};

// Runs `binary args...` to completion or at most `timeout` (then SIGKILL).
RunResult RunBinary(const std::string& binary, const std::vector<std::string>& args,
                    std::chrono::seconds timeout, const TempFolder& folder);

class ServerChild {
 public:
  // uwb-server --listen 127.0.0.1:0 `args`; waits (bounded) for its "server.started" line.
  ServerChild(const std::vector<std::string>& args, const TempFolder& folder,
              const std::string& name);
  ~ServerChild();
  ServerChild(const ServerChild&) = delete;
  ServerChild& operator=(const ServerChild&) = delete;

  int port() const { return port_; }  // 0 if it did not start
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  bool running();
  std::string Log() const;
  // Waits until the log holds `needle` (e.g. "event=positions.watch_started", logged at debug
  // level); false after 60 s, a bound against a hang only.
  bool WaitForLog(const std::string& needle) const;
  // Sends `signal` and waits (bounded) for the exit; the exit code, or -1 if it had to be killed.
  int Stop(int signal);

 private:
  std::string log_path_;
  pid_t pid_ = -1;
  int port_ = 0;
};

std::string ReadFile(const std::string& path);

}  // namespace uwb::test
