#include "tests/rpc/server_process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

namespace uwb::test {
namespace {

int ExitCode(int status) {
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

}  // namespace

ServerProcess::ServerProcess(const std::vector<std::string>& args, std::filesystem::path log,
                             int open_files_limit)
    : log_(std::move(log)) {
  std::vector<std::string> argv_storage = {"uwb-server"};
  argv_storage.insert(argv_storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  const std::string log_path = log_.string();
  // Emptied here, not in the child: a log reused from an earlier process must not be read as
  // this one's before the child gets to truncate it.
  std::ofstream(log_path, std::ios::trunc);
  pid_ = fork();
  if (pid_ == 0) {
    const int fd = open(log_path.c_str(), O_WRONLY | O_APPEND);
    if (fd >= 0) {
      dup2(fd, STDOUT_FILENO);
      dup2(fd, STDERR_FILENO);
    }
    if (open_files_limit > 0) {
      const rlimit limit{static_cast<rlim_t>(open_files_limit),
                         static_cast<rlim_t>(open_files_limit)};
      setrlimit(RLIMIT_NOFILE, &limit);
    }
    execv(UWB_SERVER_BINARY, argv.data());
    _exit(127);
  }
}

ServerProcess::~ServerProcess() {
  if (!exit_code_) Stop(SIGKILL);
}

std::optional<int> ServerProcess::WaitExit(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!exit_code_) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      exit_code_ = ExitCode(status);
    } else if (std::chrono::steady_clock::now() >= deadline) {
      break;
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  return exit_code_;
}

bool ServerProcess::WaitForLog(const std::string& text, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    if (Log().find(text) != std::string::npos) return true;
    const bool exited = WaitExit(std::chrono::milliseconds(0)).has_value();
    if (exited) return Log().find(text) != std::string::npos;
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

std::string ServerProcess::Log() const {
  std::ifstream in(log_);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

int ServerProcess::Stop(int signal) {
  if (!exit_code_) {
    kill(pid_, signal);
    int status = 0;
    waitpid(pid_, &status, 0);
    exit_code_ = ExitCode(status);
  }
  return *exit_code_;
}

std::vector<std::string> LinesWith(const std::string& log, const std::vector<std::string>& parts) {
  std::vector<std::string> lines;
  std::istringstream in(log);
  for (std::string line; std::getline(in, line);) {
    bool all = true;
    for (const std::string& p : parts) all = all && line.find(p) != std::string::npos;
    if (all) lines.push_back(line);
  }
  return lines;
}

int ListeningPort(const std::string& log, const char* event) {
  std::smatch m;
  const std::regex started(std::string("event=") + event + R"(\.started listen=\S+ port=([0-9]+))");
  return std::regex_search(log, m, started) ? std::stoi(m[1]) : 0;
}

}  // namespace uwb::test
