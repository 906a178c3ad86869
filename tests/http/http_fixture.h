// Test support for the HTTP API: an in-process uwb-server with its HTTP listener on a free
// loopback port (tokens of tests/rpc/test_server.h), a simulated site whose devices are
// registered through the HTTP API and whose tag exchanges arrive through real gRPC ingest, plain
// HTTP requests, and a push feed reader. Not thread-safe unless said.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "client/connection.h"
#include "client/sim/scenario.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/positioning.pb.h"

namespace uwb::test {

// WithTestTokens() with the HTTP listener on 127.0.0.1, a port of its choosing.
ServerConfig WithHttp();

// How long a test waits for something the server will do before it calls it a hang: only a
// bound against hanging, far beyond what any machine, sanitizer or load takes.
inline constexpr std::chrono::seconds kWaitLimit{60};

// Polls `done` until it holds (true) or `limit` has passed (false).
bool WaitUntil(const std::function<bool()>& done, std::chrono::milliseconds limit = kWaitLimit);

// The tracker's clock for a test server (TrackerOptions::now): real time plus what
// SettleTracker added, so deadlines run on their own and a test moves past them instead of
// sleeping. Copies share one offset; it lives as long as the server's copy.
class TrackerClock {
 public:
  // Makes it the clock of the tracker of servers started with `config`.
  void Install(ServerConfig& config) const;
  void Advance(std::chrono::milliseconds by) { *offset_ms_ += by.count(); }

 private:
  std::shared_ptr<std::atomic<int64_t>> offset_ms_ = std::make_shared<std::atomic<int64_t>>(0);
};

// Settles the tracker of `server`, whose clock is `clock`: waits until it has taken every
// sample offered to it so far (ingest offers a batch before acknowledging it, so everything an
// IngestOverGrpc that returned sent), moves the clock past every deadline of the epochs left
// open (the last round of each tag, which no later range completes) and waits until the
// tracker has solved them and stored every fix. Afterwards its counts and the stored positions
// are final until more samples come; the push feeds may still be delivering. False if that
// took longer than kWaitLimit.
[[nodiscard]] bool SettleTracker(UwbServer& server, TrackerClock& clock);

// The value of the unlabelled sample `name` on GET /metrics; -1 when absent.
int64_t MetricValue(const UwbServer& server, const std::string& name);

// GET/POST/PUT/DELETE on the server's HTTP port with `token` (none when empty).
httplib::Result HttpGet(const UwbServer& server, const std::string& path, const std::string& token);
httplib::Result HttpSend(const UwbServer& server, const std::string& method,
                         const std::string& path, const std::string& token,
                         const std::string& body);

// A site of 8 surveyed anchors and `tags` tags walking for `duration_s` at 10 Hz. The devices
// are registered (with their true positions and delays, so fixes are good without a
// calibration) by the operator through POST /api/v1/devices.
sim::Simulation SimulatedWalk(int tags, double duration_s, uint64_t seed);
void RegisterDevices(const UwbServer& server, const sim::Simulation& walk);
// Streams `samples` over gRPC as `gateway`; every batch acknowledged when it returns.
void IngestOverGrpc(const UwbServer& server, const std::string& gateway,
                    const std::vector<RangingSample>& samples);

struct FeedEvent {
  std::string name;  // subscribed, message, skipped
  std::string data;  // the JSON of its data line
};

// Reads GET `path` as Server-Sent Events on its own thread until destroyed (or the server ends
// the feed). Thread-safe accessors.
class FeedReader {
 public:
  FeedReader(const UwbServer& server, const std::string& path, const std::string& token);
  ~FeedReader();
  std::vector<FeedEvent> events() const;
  // CountPositions(events()), parsing only the events that came since the last call.
  int positions() const;
  // Waits up to `timeout` until `predicate(events)` holds; returns whether it did.
  bool WaitFor(const std::function<bool(const std::vector<FeedEvent>&)>& predicate,
               std::chrono::milliseconds timeout) const;
  bool ended() const { return ended_; }
  // What arrived after the last complete event (an error reply's JSON body).
  std::string unparsed() const;
  int status() const { return status_; }

 private:
  void Feed(const char* data, size_t size);

  httplib::Client client_;
  mutable std::mutex mu_;
  std::vector<FeedEvent> events_;
  std::string partial_;
  std::atomic<bool> stop_{false}, ended_{false};
  std::atomic<int> status_{0};
  mutable std::mutex count_mu_;
  mutable size_t counted_events_ = 0;  // guarded by count_mu_
  mutable int positions_ = 0;          // guarded by count_mu_
  std::thread thread_;
};

// The positions in every `message` event of `events`.
int CountPositions(const std::vector<FeedEvent>& events);

// The positions of a `message` event's payload, each parsed as a uwb.v1.TagPosition (a parse
// failure fails the test).
std::vector<v1::TagPosition> PayloadPositions(const std::string& data);

// `json` read as a `Message` (protobuf's JSON mapping); a parse error fails the test.
template <class Message>
Message Parse(const std::string& json) {
  Message m;
  const auto status = google::protobuf::util::JsonStringToMessage(json, &m);
  EXPECT_TRUE(status.ok()) << status.message() << " in " << json;
  return m;
}

}  // namespace uwb::test
