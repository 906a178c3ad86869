// The push feed over real HTTP: fixes of a simulated walk (ingested over gRPC) reach every
// subscriber, filtered by tag, equal to the stored positions; a client that stops reading
// skips (counted, and told) while ingest and the other clients go on; the client limit; feeds
// end at once on shutdown.
#include "server/http/feed.h"

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <map>
#include <regex>
#include <set>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/http/http_fixture.h"
#include "tests/storage/test_util.h"

namespace uwb {
namespace {

using test::CountPositions;
using test::FeedEvent;
using test::FeedReader;
using test::kOperatorToken;
using test::kViewerToken;
using test::kWaitLimit;
using test::MetricValue;
using test::WaitUntil;

// A position tracker on a store of its own, for a hub tested without a server.
struct HubTracker {
  storage::test::TempDir dir;
  absl::StatusOr<std::unique_ptr<storage::Store>> store;
  std::unique_ptr<live::PositionTracker> tracker;
  HubTracker() {
    storage::StoreOptions options;
    options.path = dir.File("uwb.db");
    store = storage::Store::Open(options);
    if (store.ok()) tracker = std::make_unique<live::PositionTracker>(**store);
  }
};

// An item of tag `tag` whose JSON is the number k.
http::FeedItem Item(const std::string& tag, int k) { return {tag, {}, std::to_string(k)}; }

bool Subscribed(const std::vector<FeedEvent>& events) {
  return !events.empty() && events[0].name == "subscribed";
}

// The positions of `tag` stored by the server, by time.
std::map<int64_t, v1::TagPosition> StoredTrack(const UwbServer& server, const std::string& tag) {
  httplib::Result r = test::HttpGet(server, "/api/v1/positions/" + tag + "/track", kViewerToken);
  EXPECT_TRUE(r && r->status == 200);
  std::map<int64_t, v1::TagPosition> out;
  if (!r) return out;
  for (const v1::TagPosition& p :
       test::PayloadPositions(absl::StrCat("{\"payload\":", r->body.substr(r->body.find('[')))))
    out[p.time_ns()] = p;
  return out;
}

TEST(FeedTest, DeliversEveryFixOfTheWalkFilteredByTag) {
  test::TempDir dir("http-feed");
  ServerConfig config = test::WithHttp();
  test::TrackerClock clock;
  clock.Install(config);
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const sim::Simulation walk = test::SimulatedWalk(2, 3, 7);
  test::RegisterDevices(*server, walk);
  FeedReader t1(*server, "/api/v1/feed?topic=location_updates&tag_id=T1", kViewerToken);
  FeedReader all(*server, "/api/v1/feed", kOperatorToken);
  ASSERT_TRUE(t1.WaitFor(Subscribed, kWaitLimit));
  ASSERT_TRUE(all.WaitFor(Subscribed, kWaitLimit));
  EXPECT_EQ(t1.status(), 200);

  test::IngestOverGrpc(*server, "gw-walk", walk.samples);
  ASSERT_TRUE(test::SettleTracker(*server, clock));  // every fix solved and stored
  const std::map<int64_t, v1::TagPosition> stored_t0 = StoredTrack(*server, "T0");
  const std::map<int64_t, v1::TagPosition> stored_t1 = StoredTrack(*server, "T1");
  ASSERT_GE(stored_t1.size(), 25u);
  EXPECT_EQ(static_cast<int64_t>(stored_t0.size() + stored_t1.size()),
            server->tracker().stats().fixes);
  // A fast client gets every fix, in the envelope documented in the README.
  ASSERT_TRUE(all.WaitFor(
      [&](const auto& events) {
        return CountPositions(events) == static_cast<int>(stored_t0.size() + stored_t1.size());
      },
      kWaitLimit))
      << CountPositions(all.events()) << " of " << stored_t0.size() + stored_t1.size();
  ASSERT_TRUE(t1.WaitFor(
      [&](const auto& events) {
        return CountPositions(events) == static_cast<int>(stored_t1.size());
      },
      kWaitLimit))
      << CountPositions(t1.events()) << " of " << stored_t1.size();

  const std::vector<FeedEvent> events = t1.events();
  const std::regex subscribed(
      R"(\{"event":"subscribed","topic":"location_updates","subscription_id":([0-9]+)\})");
  std::smatch id;
  ASSERT_TRUE(std::regex_match(events[0].data, id, subscribed)) << events[0].data;
  const std::string envelope =
      absl::StrCat(R"({"event":"message","topic":"location_updates","subscription_id":)",
                   id[1].str(), R"(,"payload":[)");
  std::set<int64_t> seen;
  for (size_t k = 1; k < events.size(); ++k) {
    ASSERT_EQ(events[k].name, "message");
    EXPECT_EQ(events[k].data.rfind(envelope, 0), 0u) << events[k].data;
    for (const v1::TagPosition& p : test::PayloadPositions(events[k].data)) {
      EXPECT_EQ(p.tag_id(), "T1");
      ASSERT_TRUE(stored_t1.count(p.time_ns())) << p.time_ns();
      // The pushed fix is the stored one, field by field (one conversion serves both).
      EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(p, stored_t1.at(p.time_ns())));
      EXPECT_TRUE(seen.insert(p.time_ns()).second) << "twice: " << p.time_ns();
    }
  }
  EXPECT_EQ(MetricValue(*server, "uwb_http_feed_clients"), 2);
  EXPECT_EQ(MetricValue(*server, "uwb_http_feed_items_skipped_total"), 0);
}

// A client that connects, subscribes and then reads nothing, with a tiny receive buffer.
class StalledClient {
 public:
  StalledClient(int port, const std::string& path) {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    const int small = 4096;
    setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    EXPECT_EQ(connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    const std::string request = absl::StrCat("GET ", path, " HTTP/1.1\r\nHost: x\r\n",
                                             "Authorization: Bearer ", kViewerToken, "\r\n\r\n");
    EXPECT_EQ(send(fd_, request.data(), request.size(), 0), static_cast<ssize_t>(request.size()));
  }
  ~StalledClient() { close(fd_); }
  // Reads for up to `timeout` until `text` has arrived; returns what was read.
  std::string ReadUntil(const std::string& text, std::chrono::milliseconds timeout) {
    std::string got;
    timeval tv{0, 100'000};
    setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    char buffer[65536];
    while (got.find(text) == std::string::npos && std::chrono::steady_clock::now() < deadline) {
      const ssize_t n = recv(fd_, buffer, sizeof buffer, 0);
      if (n == 0) break;
      if (n > 0) got.append(buffer, static_cast<size_t>(n));
    }
    return got;
  }

 private:
  int fd_ = -1;
};

TEST(FeedTest, AStalledClientSkipsWhileIngestAndOtherClientsGoOn) {
  test::TempDir dir("http-feed-slow");
  ServerConfig config = test::WithHttp();
  // Room for a fast reader descheduled for a second on a loaded machine, far less than the walk.
  config.http.feed.client_queue = 1024;
  config.http.limits.socket_send_buffer_bytes =
      4096;  // the kernel holds little for the stalled one
  // The stalled client is not dropped however long the ingest below takes: this test is about
  // skipping, not about the write timeout.
  config.http.limits.write_timeout = std::chrono::seconds(600);
  test::TrackerClock clock;
  clock.Install(config);
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const sim::Simulation walk = test::SimulatedWalk(50, 4, 9);
  test::RegisterDevices(*server, walk);
  StalledClient stalled(server->http_port(), "/api/v1/feed");
  FeedReader fast(*server, "/api/v1/feed", kViewerToken);
  ASSERT_TRUE(fast.WaitFor(Subscribed, kWaitLimit));
  ASSERT_TRUE(WaitUntil([&] { return MetricValue(*server, "uwb_http_feed_clients") == 2; }))
      << "the stalled client never subscribed";

  // Every batch is acknowledged although one client reads nothing. The walk goes in ten parts,
  // each well under the fast client's queue, and the next part waits until the fast client has
  // read every fix so far: ingest runs far faster than a reader on a loaded machine, so one burst
  // could overflow a reader that is merely descheduled, which is not what this test is about.
  const size_t parts = 10;
  const size_t per_part = (walk.samples.size() + parts - 1) / parts;
  for (size_t p = 0; p < parts; ++p) {
    const size_t begin = std::min(walk.samples.size(), p * per_part);
    const size_t end = std::min(walk.samples.size(), begin + per_part);
    test::IngestOverGrpc(*server, absl::StrCat("gw-walk-", p),
                         {walk.samples.begin() + static_cast<std::ptrdiff_t>(begin),
                          walk.samples.begin() + static_cast<std::ptrdiff_t>(end)});
    ASSERT_TRUE(WaitUntil([&] {
      const int64_t solved = server->tracker().stats().fixes;
      return solved > 0 && fast.positions() >= solved;
    })) << "part "
        << p << ": the fast client read " << fast.positions() << " of "
        << server->tracker().stats().fixes;
  }
  int64_t skipped = 0;
  EXPECT_TRUE(WaitUntil([&] {
    skipped = MetricValue(*server, "uwb_http_feed_items_skipped_total");
    return skipped > 0;
  }));
  // Once it reads again it is told how many it missed.
  const std::string got = stalled.ReadUntil("event: skipped", kWaitLimit);
  std::smatch m;
  ASSERT_TRUE(std::regex_search(got, m, std::regex(R"("skipped":([0-9]+)\})"))) << got.size();
  EXPECT_GT(std::stoll(m[1]), 0);

  // The fast client lost nothing: once the last epochs are solved, it gets every fix.
  ASSERT_TRUE(test::SettleTracker(*server, clock));
  const int64_t fixes = server->tracker().stats().fixes;
  ASSERT_GT(fixes, 50 * 30);  // ~41 epochs per tag in 4 s
  EXPECT_TRUE(WaitUntil([&] { return fast.positions() >= fixes; }));
  EXPECT_EQ(fast.positions(), fixes);
  for (const FeedEvent& e : fast.events()) EXPECT_NE(e.name, "skipped") << e.data;
  std::printf("%lld fixes; the stalled client skipped %lld\n", static_cast<long long>(fixes),
              static_cast<long long>(MetricValue(*server, "uwb_http_feed_items_skipped_total")));
}

// The hub alone: a client is woken once per min_interval however often the tracker publishes,
// and what came meanwhile is one batch.
TEST(FeedTest, ItemsPublishedWithinMinIntervalAreOneBatch) {
  HubTracker source;
  ASSERT_TRUE(source.tracker) << source.store.status();
  live::PositionTracker& tracker = *source.tracker;
  http::FeedOptions options;
  options.min_interval = std::chrono::milliseconds(300);
  http::FeedHub hub(tracker, nullptr, options);
  auto sub = hub.Subscribe(http::kLocationUpdates, {});
  ASSERT_TRUE(sub.ok()) << sub.status();
  using Source = http::FeedHub::Subscription::Source;
  hub.Publish(Source::kTrackerFixes, {Item("T0", 0)});
  // The hub notes when it handed out the first batch, after this.
  const auto first = std::chrono::steady_clock::now();
  EXPECT_EQ((*sub)->Wait(kWaitLimit).items.size(), 1u) << "the first at once";
  // Three more publishes, all before the client asks (so the outcome does not hang on when a
  // thread is scheduled): although they are there at once, the client is not woken before
  // min_interval has passed since the first batch, and then gets them as one.
  for (int k = 1; k <= 3; ++k) hub.Publish(Source::kTrackerFixes, {Item("T0", k)});
  const http::FeedHub::Subscription::Batch gathered = (*sub)->Wait(kWaitLimit);
  EXPECT_GE(std::chrono::steady_clock::now() - first, options.min_interval);
  ASSERT_EQ(gathered.items.size(), 3u) << "published separately, sent as one batch";
  EXPECT_EQ(*gathered.items[0], "1");
  EXPECT_EQ(*gathered.items[1], "2");
  EXPECT_EQ(*gathered.items[2], "3");
  hub.Stop();
  EXPECT_TRUE((*sub)->Wait(kWaitLimit).stopped);
}

// Every subscription reads the one shared history; one that falls more than client_queue
// items behind loses its oldest unread, and is told how many of those its filter wanted.
TEST(FeedTest, ASubscriptionBehindTheHistoryCountsOnlyTheItemsItWanted) {
  HubTracker source;
  ASSERT_TRUE(source.tracker) << source.store.status();
  live::PositionTracker& tracker = *source.tracker;
  http::FeedOptions options;
  options.client_queue = 10;
  options.min_interval = std::chrono::milliseconds(0);
  http::FeedHub hub(tracker, nullptr, options);
  auto all = hub.Subscribe(http::kLocationUpdates, {});
  auto only_t1 = hub.Subscribe(http::kLocationUpdates, {{"T1"}, {}});
  ASSERT_TRUE(all.ok() && only_t1.ok());
  using Source = http::FeedHub::Subscription::Source;
  // 3 blocks of 6 items (T0 T1 T2 T0 T1 T2): the history keeps >= 10, so the first goes.
  for (int b = 0; b < 3; ++b) {
    std::vector<http::FeedItem> block;
    for (int k = 0; k < 6; ++k) block.push_back(Item(absl::StrCat("T", k % 3), 6 * b + k));
    hub.Publish(Source::kTrackerFixes, std::move(block));
  }
  http::FeedHub::Subscription::Batch a = (*all)->Wait(std::chrono::seconds(1));
  EXPECT_EQ(a.skipped, 6);
  ASSERT_EQ(a.items.size(), 12u);
  EXPECT_EQ(*a.items.front(), "6");
  EXPECT_EQ(*a.items.back(), "17");
  http::FeedHub::Subscription::Batch t1 = (*only_t1)->Wait(std::chrono::seconds(1));
  EXPECT_EQ(t1.skipped, 2) << "T1 twice in the lost block";
  ASSERT_EQ(t1.items.size(), 4u);
  EXPECT_EQ(*t1.items.front(), "7");
  EXPECT_EQ(hub.stats().items_skipped, 8);
  EXPECT_EQ(hub.stats().items_sent, 16);
  // Read up: nothing more is lost, and a new item is there at once.
  hub.Publish(Source::kTrackerFixes, {Item("T1", 18)});
  EXPECT_EQ((*all)->Wait(std::chrono::seconds(1)).skipped, 0);
  http::FeedHub::Subscription::Batch next = (*only_t1)->Wait(std::chrono::seconds(1));
  EXPECT_EQ(next.skipped, 0);
  ASSERT_EQ(next.items.size(), 1u);
  EXPECT_EQ(*next.items[0], "18");
  EXPECT_EQ(hub.stats().queued_items, 0);
  hub.Stop();
}

TEST(FeedTest, SseMessagesHoldAtMostMaxBatchItems) {
  const std::vector<std::string> json = {"1", "2", "3", "4", "5", "6", "7"};
  std::vector<const std::string*> items;
  for (const std::string& j : json) items.push_back(&j);
  std::string out = "event: skipped\n\n";
  http::AppendSseMessages(R"({"event":"message")", items, 5, out);
  EXPECT_EQ(out,
            "event: skipped\n\n"
            "event: message\ndata: {\"event\":\"message\",\"payload\":[1,2,3,4,5]}\n\n"
            "event: message\ndata: {\"event\":\"message\",\"payload\":[6,7]}\n\n");
  std::string none;
  http::AppendSseMessages("{}", {}, 5, none);
  EXPECT_EQ(none, "");
}

TEST(FeedTest, ClientsBeyondTheLimitAreRefused) {
  test::TempDir dir("http-feed-limit");
  ServerConfig config = test::WithHttp();
  config.http.feed.max_clients = 2;
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  auto first = std::make_unique<FeedReader>(*server, "/api/v1/feed", kViewerToken);
  FeedReader second(*server, "/api/v1/feed", kViewerToken);
  ASSERT_TRUE(first->WaitFor(Subscribed, kWaitLimit));
  ASSERT_TRUE(second.WaitFor(Subscribed, kWaitLimit));
  httplib::Result third = test::HttpGet(*server, "/api/v1/feed", kViewerToken);
  ASSERT_TRUE(third);
  EXPECT_EQ(third->status, 429);
  EXPECT_NE(third->body.find("RESOURCE_EXHAUSTED"), std::string::npos);
  EXPECT_NE(third->body.find("--http-max-feed-clients"), std::string::npos) << third->body;
  // The API still answers while the feeds hold their workers.
  httplib::Result api = test::HttpGet(*server, "/api/v1/positions", kViewerToken);
  ASSERT_TRUE(api);
  EXPECT_EQ(api->status, 200);
  first.reset();  // its slot is freed once the server notices (at the next heartbeat)
  EXPECT_TRUE(WaitUntil([&] { return MetricValue(*server, "uwb_http_feed_clients") < 2; }));
  FeedReader fourth(*server, "/api/v1/feed", kViewerToken);
  EXPECT_TRUE(fourth.WaitFor(Subscribed, kWaitLimit));
}

TEST(FeedTest, ShutdownEndsOpenFeedsAtOnce) {
  test::TempDir dir("http-feed-stop");
  ServerConfig config = test::WithHttp();
  // No heartbeat ends them by chance; a feed the shutdown did not end would hold it that long.
  config.http.feed.heartbeat = std::chrono::minutes(10);
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  FeedReader a(*server, "/api/v1/feed", kViewerToken);
  FeedReader b(*server, "/api/v1/feed?tag_id=T1", kViewerToken);
  ASSERT_TRUE(a.WaitFor(Subscribed, kWaitLimit));
  ASSERT_TRUE(b.WaitFor(Subscribed, kWaitLimit));
  // And an idle keep-alive connection.
  httplib::Client idle("127.0.0.1", server->http_port());
  idle.set_keep_alive(true);
  ASSERT_TRUE(idle.Get("/healthz"));
  const auto start = std::chrono::steady_clock::now();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::minutes(10));
  const auto took = std::chrono::steady_clock::now() - start;
  // Far below the 10 min of grace and of heartbeat that waiting for either would take, and
  // far above what a shutdown takes on any machine.
  EXPECT_LT(took, kWaitLimit);
  std::printf(
      "shutdown with two open feeds took %lld ms\n",
      static_cast<long long>(std::chrono::duration_cast<std::chrono::milliseconds>(took).count()));
  EXPECT_TRUE(a.WaitFor([&](const auto&) { return a.ended(); }, kWaitLimit));
  EXPECT_TRUE(b.WaitFor([&](const auto&) { return b.ended(); }, kWaitLimit));
}

}  // namespace
}  // namespace uwb
