// The hostile program's attackers, each on threads of its own until Stop, each from a loopback
// source address of its own (127.0.0.2 and up) so that the server sees them as other clients
// than the honest ones (127.0.0.1): slowloris heads, slow bodies, chunked floods, connection
// storms to descriptor exhaustion, malformed HTTP and HTTP/2, huge list requests, and one
// gateway token hoarding ingest streams. Each counts what happened to it by outcome, so that a
// run shows the attack was real (the server refused, dropped or answered it) and not a no-op.
// Thread-safe.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace uwb::hostile {

struct Targets {
  int http_port = 0;
  int grpc_port = 0;
  std::string viewer_token, operator_token;
  std::string hoarder_token;   // a gateway token, used only by the hoarder
  std::string tag_with_track;  // a tag whose track the huge list requests ask for
};

class Attacker {
 public:
  explicit Attacker(std::string name) : name_(std::move(name)) {}
  virtual ~Attacker();
  void Start();
  void Stop();
  const std::string& name() const { return name_; }
  std::map<std::string, int64_t> outcomes() const;
  // The largest reply, bytes, the attacker received (huge list requests), by route.
  std::map<std::string, int64_t> largest_replies() const;

 protected:
  virtual void Run() = 0;  // until stopping()
  // Ends what Run blocks on (cancels calls); called once by Stop, before joining.
  virtual void Interrupt() {}
  bool stopping() const { return stop_; }
  void Count(const std::string& outcome, int64_t n = 1);
  void Largest(const std::string& route, int64_t bytes);
  // Sleeps in small steps; false once stopped.
  bool Pause(std::chrono::milliseconds duration) const;

 private:
  const std::string name_;
  std::atomic<bool> stop_{false}, done_{false};
  mutable std::mutex mu_;
  std::map<std::string, int64_t> outcomes_, largest_;
  std::thread thread_;
};

// Every attacker of the program, not started.
std::vector<std::unique_ptr<Attacker>> MakeAttackers(const Targets& targets);

}  // namespace uwb::hostile
