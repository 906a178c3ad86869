#include "tests/http/http_fixture.h"

#include <regex>

#include "absl/strings/str_cat.h"
#include "client/gateway_stream.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"

namespace uwb::test {

ServerConfig WithHttp() {
  ServerConfig config = WithTestTokens();
  config.http.listen = "127.0.0.1:0";
  config.http.feed.heartbeat = std::chrono::milliseconds(200);
  return config;
}

bool WaitUntil(const std::function<bool()>& done, std::chrono::milliseconds limit) {
  const auto deadline = std::chrono::steady_clock::now() + limit;
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

namespace {

// Far past the longest wait of an open epoch (10 x epoch_deadline, 100 ms by default) and far
// short of tag_idle (10 min by default), which would forget the tags.
constexpr std::chrono::seconds kPastEveryDeadline{30};

// Waits until the tracker's worker has finished two more passes: the first may have begun
// before the caller's last change (samples offered, the clock moved), the second saw it.
bool WaitForTwoPasses(const live::PositionTracker& tracker) {
  const int64_t seen = tracker.stats().passes;
  return WaitUntil([&] { return tracker.stats().passes >= seen + 2; });
}

}  // namespace

void TrackerClock::Install(ServerConfig& config) const {
  EXPECT_LT(10 * config.positioning.epoch_deadline, kPastEveryDeadline);
  EXPECT_GT(config.positioning.tag_idle, 2 * kPastEveryDeadline);
  config.positioning.now = [offset_ms = offset_ms_] {
    return std::chrono::steady_clock::now() + std::chrono::milliseconds(offset_ms->load());
  };
}

bool SettleTracker(UwbServer& server, TrackerClock& clock) {
  live::PositionTracker& tracker = server.tracker();
  if (!WaitForTwoPasses(tracker)) return false;  // every sample offered is taken
  clock.Advance(kPastEveryDeadline);
  if (!WaitForTwoPasses(tracker)) return false;  // every open epoch is solved
  // And every fix published is in the position history (or counted as not stored).
  return WaitUntil([&] {
    const live::TrackerStats s = tracker.stats();
    return s.fixes_stored + s.fixes_not_stored >= s.fixes;
  });
}

int64_t MetricValue(const UwbServer& server, const std::string& name) {
  httplib::Result r = HttpGet(server, "/metrics", kViewerToken);
  EXPECT_TRUE(r && r->status == 200);
  std::smatch m;
  const std::string body = r ? r->body : "";
  if (!std::regex_search(body, m, std::regex("\n" + name + " ([0-9]+)\n"))) return -1;
  return std::stoll(m[1]);
}

namespace {

httplib::Headers HeadersWith(const std::string& token) {
  httplib::Headers headers;
  if (!token.empty()) headers.emplace("Authorization", "Bearer " + token);
  return headers;
}

}  // namespace

httplib::Result HttpGet(const UwbServer& server, const std::string& path,
                        const std::string& token) {
  httplib::Client client("127.0.0.1", server.http_port());
  return client.Get(path.c_str(), HeadersWith(token));
}

httplib::Result HttpSend(const UwbServer& server, const std::string& method,
                         const std::string& path, const std::string& token,
                         const std::string& body) {
  httplib::Client client("127.0.0.1", server.http_port());
  const httplib::Headers headers = HeadersWith(token);
  if (method == "POST") return client.Post(path.c_str(), headers, body, "application/json");
  if (method == "PUT") return client.Put(path.c_str(), headers, body, "application/json");
  return client.Delete(path.c_str(), headers);
}

sim::Simulation SimulatedWalk(int tags, double duration_s, uint64_t seed) {
  sim::SiteParams site;
  site.anchors = 8;
  site.tags = tags;
  site.three_d = true;
  site.anchor_samples_min = site.anchor_samples_max = 0;
  site.duration_s = duration_s;
  return sim::SimulateSite(site, {}, {}, seed);
}

void RegisterDevices(const UwbServer& server, const sim::Simulation& walk) {
  for (const sim::TruthDevice& d : walk.truth.devices) {
    std::string body = absl::StrCat("{\"id\":\"", d.id, "\",\"role\":\"",
                                    d.is_anchor ? "DEVICE_ROLE_ANCHOR" : "DEVICE_ROLE_TAG",
                                    "\",\"delay_ticks\":", d.delay_ticks);
    if (d.position_m) {
      absl::StrAppend(&body, ",\"position\":{\"x_m\":", d.position_m->x(),
                      ",\"y_m\":", d.position_m->y(), ",\"z_m\":", d.position_m->z(), "}");
    }
    httplib::Result r = HttpSend(server, "POST", "/api/v1/devices", kOperatorToken, body + "}");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 201) << r->body;
  }
}

void IngestOverGrpc(const UwbServer& server, const std::string& gateway,
                    const std::vector<RangingSample>& samples) {
  client::GatewayOptions options;
  options.gateway_id = gateway;
  options.max_reconnects = 2;
  client::GatewayStream stream(ConnectionTo(server, kGatewayToken), options);
  for (const RangingSample& s : samples) ASSERT_TRUE(stream.Add(s).ok());
  ASSERT_TRUE(stream.Close().ok());
}

FeedReader::FeedReader(const UwbServer& server, const std::string& path, const std::string& token)
    : client_("127.0.0.1", server.http_port()) {
  // Longer than any heartbeat a test sets: a feed ends only when the server or the test ends it.
  client_.set_read_timeout(std::chrono::minutes(15));
  thread_ = std::thread([this, path, headers = HeadersWith(token)] {
    httplib::Result r = client_.Get(
        path.c_str(), headers,
        [this](const httplib::Response& response) {
          status_ = response.status;
          return true;
        },
        [this](const char* data, size_t size) {
          Feed(data, size);
          return !stop_;
        });
    if (r) status_ = r->status;
    ended_ = true;
  });
}

FeedReader::~FeedReader() {
  stop_ = true;
  client_.stop();
  thread_.join();
}

void FeedReader::Feed(const char* data, size_t size) {
  std::lock_guard lock(mu_);
  partial_.append(data, size);
  for (size_t end; (end = partial_.find("\n\n")) != std::string::npos;) {
    const std::string block = partial_.substr(0, end);
    partial_.erase(0, end + 2);
    FeedEvent event;
    size_t start = 0;
    while (start <= block.size()) {
      size_t line_end = block.find('\n', start);
      if (line_end == std::string::npos) line_end = block.size();
      const std::string line = block.substr(start, line_end - start);
      if (line.rfind("event: ", 0) == 0) event.name = line.substr(7);
      if (line.rfind("data: ", 0) == 0) event.data = line.substr(6);
      start = line_end + 1;
    }
    if (!event.name.empty()) events_.push_back(std::move(event));  // comments are heartbeats
  }
}

std::string FeedReader::unparsed() const {
  std::lock_guard lock(mu_);
  return partial_;
}

std::vector<FeedEvent> FeedReader::events() const {
  std::lock_guard lock(mu_);
  return events_;
}

int FeedReader::positions() const {
  std::lock_guard count_lock(count_mu_);
  std::vector<FeedEvent> fresh;
  {
    std::lock_guard lock(mu_);
    fresh.assign(events_.begin() + static_cast<std::ptrdiff_t>(counted_events_), events_.end());
  }
  counted_events_ += fresh.size();
  positions_ += CountPositions(fresh);
  return positions_;
}

bool FeedReader::WaitFor(const std::function<bool(const std::vector<FeedEvent>&)>& predicate,
                         std::chrono::milliseconds timeout) const {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (predicate(events())) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return predicate(events());
}

int CountPositions(const std::vector<FeedEvent>& events) {
  int n = 0;
  for (const FeedEvent& e : events) {
    if (e.name == "message") n += static_cast<int>(PayloadPositions(e.data).size());
  }
  return n;
}

std::vector<v1::TagPosition> PayloadPositions(const std::string& data) {
  std::vector<v1::TagPosition> out;
  const size_t start = data.find("\"payload\":[");
  EXPECT_NE(start, std::string::npos) << data;
  if (start == std::string::npos) return out;
  // Splits the array's top-level objects (strings may hold braces).
  int depth = 0;
  bool in_string = false;
  size_t object_start = 0;
  for (size_t k = start + 11; k < data.size(); ++k) {
    const char c = data[k];
    if (in_string) {
      if (c == '\\') ++k;
      if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') in_string = true;
    if (c == '{' && depth++ == 0) object_start = k;
    if (c == '}' && --depth == 0) {
      v1::TagPosition p;
      const auto status = google::protobuf::util::JsonStringToMessage(
          data.substr(object_start, k + 1 - object_start), &p);
      EXPECT_TRUE(status.ok()) << status.message();
      out.push_back(p);
    }
    if (c == ']' && depth == 0) break;
  }
  return out;
}

}  // namespace uwb::test
