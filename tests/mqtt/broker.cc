#include "tests/mqtt/broker.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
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

int ChildExitCode(int status) {
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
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
  if (pid_ <= 0) return -1;
  if (reaped_) return ChildExitCode(status_);
  kill(pid_, signal);
  waitpid(pid_, &status_, 0);
  reaped_ = true;
  return ChildExitCode(status_);
}

std::optional<int> Child::Wait(std::chrono::milliseconds timeout) {
  if (pid_ <= 0) return -1;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!reaped_) {
    if (waitpid(pid_, &status_, WNOHANG) == pid_) {
      reaped_ = true;
      break;
    }
    if (std::chrono::steady_clock::now() > deadline) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return ChildExitCode(status_);
}

bool Child::running() {
  if (reaped_) return false;
  if (waitpid(pid_, &status_, WNOHANG) == pid_) reaped_ = true;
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
  // A bound against a hang only: a loaded machine may take its time to start the broker.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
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
                       const std::string& topic, bool persistent)
    : name_(name),
      port_(port),
      probe_topic_("uwb-test/probe/" + name),
      file_(dir / (name + ".sub")) {
  std::ofstream(file_, std::ios::trunc);
  std::vector<std::string> args = {
      "-h", "127.0.0.1", "-p", std::to_string(port), "-q", "2",          "-F", "%q %t %p",
      "-t", topic,       "-t", probe_topic_,         "-i", name + "-sub"};
  if (persistent) args.push_back("-c");
  process_ = std::make_unique<Child>(MosquittoClientBinary("mosquitto_sub"), args, file_);
}

std::vector<Message> Subscriber::AllMessages() const {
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

std::vector<Message> Subscriber::Messages() const {
  std::vector<Message> out = AllMessages();
  std::erase_if(out, [&](const Message& m) { return m.topic == probe_topic_; });
  return out;
}

bool Subscriber::WaitSubscribed(std::chrono::milliseconds limit) const {
  return WaitReaches(port_, probe_topic_, limit);
}

bool Subscriber::WaitReaches(int port, const std::string& topic,
                             std::chrono::milliseconds limit) const {
  const auto deadline = std::chrono::steady_clock::now() + limit;
  auto arrived = [&] {
    const std::vector<Message> all = AllMessages();
    return std::any_of(all.begin(), all.end(), [&](const Message& m) { return m.topic == topic; });
  };
  const std::filesystem::path log = file_.parent_path() / (name_ + ".probe.log");
  while (!arrived()) {
    const auto now = std::chrono::steady_clock::now();
    if (now > deadline) return false;
    // Once the broker has acknowledged a probe, it has routed it to every subscription live
    // then; one that was not live yet needs the next probe.
    Publish(port, topic, "probe", log,
            std::chrono::duration_cast<std::chrono::milliseconds>(deadline - now));
    // Room for the delivery before probing again (a duplicate probe is harmless, so this only
    // saves probes).
    for (int k = 0; k < 10 && !arrived(); ++k) Sleep();
  }
  return true;
}

bool Publish(int port, const std::string& topic, const std::string& payload,
             const std::filesystem::path& log, std::chrono::milliseconds limit) {
  Child pub(MosquittoClientBinary("mosquitto_pub"),
            {"-h", "127.0.0.1", "-p", std::to_string(port), "-t", topic, "-m", payload, "-q", "1"},
            log);
  return pub.Wait(limit) == 0;
}

void Subscriber::Sleep() { std::this_thread::sleep_for(std::chrono::milliseconds(20)); }

}  // namespace uwb::test
