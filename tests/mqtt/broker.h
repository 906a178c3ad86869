// Test support for the MQTT tests: a real Mosquitto broker (Debian's `mosquitto`) on a free
// loopback port with a generated config, and `mosquitto_sub` as the third-party subscriber
// writing "topic payload" lines to a file. Children get PR_SET_PDEATHSIG and are SIGKILLed and
// reaped by the destructors. Not thread-safe.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace uwb::test {

// The mosquitto binary (PATH, /usr/sbin), or "" when not installed; likewise mosquitto_sub.
std::string MosquittoBinary();
std::string MosquittoClientBinary(const std::string& name);

class Child {
 public:
  Child(const std::string& binary, const std::vector<std::string>& args,
        const std::filesystem::path& out);
  ~Child();
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;
  int Stop(int signal);  // sends it and reaps; the exit code (128 + signal when killed)
  bool running();
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  bool reaped_ = false;
};

class Broker {
 public:
  // `extra` config lines (bridges, auth) follow "listener PORT 127.0.0.1".
  Broker(const std::filesystem::path& dir, const std::string& name, const std::string& extra = "");
  bool Start();  // starts and waits (<= 5 s) until the port accepts connections
  void Stop();   // SIGTERM
  int port() const { return port_; }
  std::string url() const { return "mqtt://127.0.0.1:" + std::to_string(port_); }
  std::string Log() const;
  pid_t pid() const { return process_ ? process_->pid() : -1; }

 private:
  std::filesystem::path dir_;
  std::string name_, extra_;
  int port_;
  std::unique_ptr<Child> process_;
};

struct Message {
  std::string topic, payload;
  int qos = 0;  // as the publisher sent it (the subscription asks for 2)
};

// mosquitto_sub on `topic` (wildcards allowed) from now on, retained messages included; its file
// holds a line "<qos> <topic> <payload>" per message.
class Subscriber {
 public:
  Subscriber(const std::filesystem::path& dir, const std::string& name, int port,
             const std::string& topic);
  std::vector<Message> Messages() const;
  // Waits until `done(messages)` holds or `timeout` passes; returns whether it held.
  template <typename Done>
  bool WaitFor(Done done, std::chrono::milliseconds timeout) const {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      if (done(Messages())) return true;
      if (std::chrono::steady_clock::now() > deadline) return false;
      Sleep();
    }
  }
  const std::filesystem::path& file() const { return file_; }

 private:
  static void Sleep();
  std::filesystem::path file_;
  std::unique_ptr<Child> process_;
};

bool PortAccepts(int port);

}  // namespace uwb::test
