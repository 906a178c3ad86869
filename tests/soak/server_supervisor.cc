#include "tests/soak/server_supervisor.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"

namespace uwb::soak {
namespace {

int ExitCode(int status) {
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

std::optional<ProcStatus> ReadProcStatus(pid_t pid) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/status"));
  if (!in) return std::nullopt;
  ProcStatus status;
  bool rss = false, threads = false;
  for (std::string line; std::getline(in, line);) {
    std::istringstream fields(line);
    std::string key;
    fields >> key;
    if (key == "VmRSS:") rss = static_cast<bool>(fields >> status.rss_kib);
    if (key == "Threads:") threads = static_cast<bool>(fields >> status.threads);
    if (key == "RssAnon:") fields >> status.anon_kib;
    if (key == "RssFile:") fields >> status.file_kib;
    if (key == "RssShmem:") fields >> status.shmem_kib;
  }
  if (!rss || !threads) return std::nullopt;  // a zombie has no VmRSS
  return status;
}

ServerSupervisor::ServerSupervisor(std::string binary, std::vector<std::string> args,
                                   std::filesystem::path log_dir)
    : binary_(std::move(binary)), args_(std::move(args)), log_dir_(std::move(log_dir)) {}

ServerSupervisor::~ServerSupervisor() {
  std::lock_guard lock(mu_);
  if (pid_ > 0) {
    kill(pid_, SIGKILL);
    ReapLocked(true);
  }
}

bool ServerSupervisor::SpawnLocked() {
  ++incarnation_;
  const std::filesystem::path log = log_dir_ / absl::StrCat("server-", incarnation_, ".log");
  logs_.push_back(log);
  std::vector<std::string> argv_storage = {binary_};
  argv_storage.insert(argv_storage.end(), args_.begin(), args_.end());
  std::vector<char*> argv;
  for (std::string& a : argv_storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  const std::string log_path = log.string();
  const pid_t parent = getpid();
  pid_ = fork();
  if (pid_ == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(126);  // the soak died before prctl
    if (open_files_limit_ > 0) {
      rlimit limit{};
      getrlimit(RLIMIT_NOFILE, &limit);
      limit.rlim_cur = static_cast<rlim_t>(open_files_limit_);
      setrlimit(RLIMIT_NOFILE, &limit);
    }
    const int fd = open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    if (fd >= 0) {
      dup2(fd, STDOUT_FILENO);
      dup2(fd, STDERR_FILENO);
    }
    execv(binary_.c_str(), argv.data());
    _exit(127);
  }
  return pid_ > 0;
}

std::optional<int> ServerSupervisor::ReapLocked(bool block) {
  if (pid_ <= 0) return std::nullopt;
  int status = 0;
  if (waitpid(pid_, &status, block ? 0 : WNOHANG) != pid_) return std::nullopt;
  pid_ = -1;
  return ExitCode(status);
}

bool ServerSupervisor::Start(std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    std::filesystem::path log;
    {
      std::lock_guard lock(mu_);
      if (!SpawnLocked()) return false;
      log = logs_.back();
    }
    for (;;) {
      if (ReadAll(log).find("server.started") != std::string::npos) {
        std::lock_guard lock(mu_);
        ++started_;
        return true;
      }
      std::optional<int> exit;
      {
        std::lock_guard lock(mu_);
        exit = ReapLocked(false);
      }
      if (exit) {
        std::lock_guard lock(mu_);
        ++failed_starts_;
        break;
      }
      if (std::chrono::steady_clock::now() >= deadline) {
        std::lock_guard lock(mu_);  // given up on, not a chaos kill: not counted
        if (pid_ > 0) kill(pid_, SIGKILL);
        ReapLocked(true);
        ++failed_starts_;
        return false;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }
  return false;
}

void ServerSupervisor::Kill() {
  std::lock_guard lock(mu_);
  if (pid_ <= 0) return;
  kill(pid_, SIGKILL);
  ReapLocked(true);
  ++kills_;
}

int ServerSupervisor::Stop(std::chrono::seconds timeout) {
  std::unique_lock lock(mu_);
  if (pid_ <= 0) return -1;
  kill(pid_, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (std::optional<int> code = ReapLocked(false)) return *code;
    lock.unlock();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    lock.lock();
  }
  kill(pid_, SIGKILL);
  return ReapLocked(true).value_or(-1);
}

void ServerSupervisor::Watch() {
  {
    std::lock_guard lock(mu_);
    if (pid_ <= 0 || !ReapLocked(false)) return;
    ++unexpected_exits_;
  }
  Start(std::chrono::seconds(60));
}

pid_t ServerSupervisor::pid() const {
  std::lock_guard lock(mu_);
  return pid_;
}
int ServerSupervisor::incarnation() const {
  std::lock_guard lock(mu_);
  return incarnation_;
}
int ServerSupervisor::kills() const {
  std::lock_guard lock(mu_);
  return kills_;
}
int ServerSupervisor::restarts() const {
  std::lock_guard lock(mu_);
  return started_ > 0 ? started_ - 1 : 0;
}
int ServerSupervisor::unexpected_exits() const {
  std::lock_guard lock(mu_);
  return unexpected_exits_;
}
int ServerSupervisor::failed_starts() const {
  std::lock_guard lock(mu_);
  return failed_starts_;
}
std::vector<std::filesystem::path> ServerSupervisor::logs() const {
  std::lock_guard lock(mu_);
  return logs_;
}

std::vector<std::string> SanitizerReports(const std::vector<std::filesystem::path>& logs) {
  static const char* const kMarkers[] = {"ERROR: AddressSanitizer", "ERROR: LeakSanitizer",
                                         "WARNING: ThreadSanitizer",
                                         "runtime error:", "SUMMARY: UndefinedBehaviorSanitizer"};
  std::vector<std::string> found;
  for (const std::filesystem::path& log : logs) {
    std::istringstream in(ReadAll(log));
    for (std::string line; std::getline(in, line);) {
      for (const char* marker : kMarkers) {
        if (line.find(marker) != std::string::npos) {
          found.push_back(absl::StrCat(log.filename().string(), ": ", line));
          break;
        }
      }
    }
  }
  return found;
}

}  // namespace uwb::soak
