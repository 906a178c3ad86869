// Test support for the MQTT tests: a real Mosquitto broker (Debian's `mosquitto`) on a free
// loopback port with a generated config, and `mosquitto_sub` as the third-party subscriber
// writing "topic payload" lines to a file. Children get PR_SET_PDEATHSIG and are SIGKILLed and
// reaped by the destructors. Not thread-safe.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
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
  // The exit code once it exits within `timeout` (reaped); nullopt while it runs.
  std::optional<int> Wait(std::chrono::milliseconds timeout);
  bool running();
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  bool reaped_ = false;
  int status_ = 0;
};

class Broker {
 public:
  // `extra` config lines (bridges, auth) follow "listener PORT 127.0.0.1".
  Broker(const std::filesystem::path& dir, const std::string& name, const std::string& extra = "");
  bool Start();  // starts and waits (<= 30 s) until the port accepts connections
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
// holds a line "<qos> <topic> <payload>" per message. It also subscribes to a probe topic of its
// own, which WaitSubscribed publishes to and Messages() leaves out. `persistent`: a session the
// broker keeps while the subscriber is away (clean session off; with broker persistence even
// across a broker restart), so what is published meanwhile is queued for it.
class Subscriber {
 public:
  Subscriber(const std::filesystem::path& dir, const std::string& name, int port,
             const std::string& topic, bool persistent = false);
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
  // Waits until the subscription is live: publishes probes to its probe topic until one
  // arrives. Messages are delivered to a client in order, so everything the broker had for it
  // before that probe (retained messages of its topics too) has arrived by then. `limit` only
  // ends a hang.
  bool WaitSubscribed(std::chrono::milliseconds limit = std::chrono::seconds(30)) const;
  // The same through another way in: probes on `topic` (which this subscription must match)
  // published to the broker on `port` (e.g. one bridged to this subscriber's) until one
  // arrives; such probes stay in Messages().
  bool WaitReaches(int port, const std::string& topic,
                   std::chrono::milliseconds limit = std::chrono::seconds(30)) const;
  const std::filesystem::path& file() const { return file_; }

 private:
  static void Sleep();
  std::vector<Message> AllMessages() const;
  std::string name_;
  int port_;
  std::string probe_topic_;
  std::filesystem::path file_;
  std::unique_ptr<Child> process_;
};

// mosquitto_pub: one message at QoS 1 to the broker on `port`, waiting (<= `limit`) until the
// broker has acknowledged it; whether it did. Its output goes to `log`.
bool Publish(int port, const std::string& topic, const std::string& payload,
             const std::filesystem::path& log,
             std::chrono::milliseconds limit = std::chrono::seconds(30));

bool PortAccepts(int port);

}  // namespace uwb::test
