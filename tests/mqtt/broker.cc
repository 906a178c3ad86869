#include "tests/mqtt/broker.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <memory>
#include <sstream>
#include <thread>

#include "tests/rpc/test_server.h"

namespace uwb::test {
namespace {

std::string Find(const std::string& name) {
  std::string path = std::getenv("PATH") ? std::getenv("PATH") : "";
  path += ":/usr/sbin:/usr/bin:/sbin";
  std::stringstream dirs(path);
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    if (dir.empty()) continue;
    const std::string candidate = dir + "/" + name;
    if (access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return "";
}

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

std::string MosquittoBinary() { return Find("mosquitto"); }
std::string MosquittoClientBinary(const std::string& name) { return Find(name); }

Child::Child(const std::string& binary, const std::vector<std::string>& args,
             const std::filesystem::path& out) {
  std::vector<std::string> storage = {binary};
  storage.insert(storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  const std::string out_path = out.string();
  pid_ = fork();
  if (pid_ == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    alarm(120);  // kept across exec: never outlives a hung test for long
    const int fd = open(out_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
    if (fd >= 0) {
      dup2(fd, STDOUT_FILENO);
      dup2(fd, STDERR_FILENO);
    }
    execv(binary.c_str(), argv.data());
    _exit(127);
  }
}

Child::~Child() {
  if (!reaped_) Stop(SIGKILL);
}

int Child::Stop(int signal) {
  if (reaped_ || pid_ <= 0) return -1;
  kill(pid_, signal);
  int status = 0;
  waitpid(pid_, &status, 0);
  reaped_ = true;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

bool Child::running() {
  if (reaped_) return false;
  int status = 0;
  if (waitpid(pid_, &status, WNOHANG) == pid_) reaped_ = true;
  return !reaped_;
}

bool PortAccepts(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const bool ok = connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  close(fd);
  return ok;
}

Broker::Broker(const std::filesystem::path& dir, const std::string& name, const std::string& extra)
    : dir_(dir), name_(name), extra_(extra), port_(FreeLoopbackPort()) {}

bool Broker::Start() {
  const std::filesystem::path config = dir_ / (name_ + ".conf");
  {
    std::ofstream out(config);
    out << "listener " << port_ << " 127.0.0.1\n"
        << "persistence false\n"
        << "set_tcp_nodelay true\n"  // as deploy/mqtt's: small messages are not held back
        << "log_dest stderr\n"
        << "log_type error\nlog_type warning\nlog_type notice\nlog_type information\n"
        << (extra_.find("allow_anonymous") == std::string::npos ? "allow_anonymous true\n" : "")
        << extra_ << "\n";
  }
  process_ = std::make_unique<Child>(MosquittoBinary(), std::vector<std::string>{"-c", config},
                                     dir_ / (name_ + ".log"));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (std::chrono::steady_clock::now() < deadline) {
    if (PortAccepts(port_)) return true;
    if (!process_->running()) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

void Broker::Stop() {
  if (process_) process_->Stop(SIGTERM);
  process_.reset();
}

std::string Broker::Log() const { return ReadAll(dir_ / (name_ + ".log")); }

Subscriber::Subscriber(const std::filesystem::path& dir, const std::string& name, int port,
                       const std::string& topic)
    : file_(dir / (name + ".sub")) {
  std::ofstream(file_, std::ios::trunc);
  process_ = std::make_unique<Child>(
      MosquittoClientBinary("mosquitto_sub"),
      std::vector<std::string>{"-h", "127.0.0.1", "-p", std::to_string(port), "-q", "2", "-F",
                               "%q %t %p", "-t", topic, "-i", name + "-sub"},
      file_);
}

std::vector<Message> Subscriber::Messages() const {
  std::vector<Message> out;
  std::stringstream lines(ReadAll(file_));
  std::string line;
  while (std::getline(lines, line)) {
    if (lines.eof()) break;  // a line still being written
    if (line.size() < 3 || line[1] != ' ') continue;
    const size_t space = line.find(' ', 2);
    if (space == std::string::npos) continue;
    out.push_back({line.substr(2, space - 2), line.substr(space + 1), line[0] - '0'});
  }
  return out;
}

void Subscriber::Sleep() { std::this_thread::sleep_for(std::chrono::milliseconds(20)); }

}  // namespace uwb::test
