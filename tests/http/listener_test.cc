// The HTTP listener's bounds (listener.h) against real sockets on loopback: slow heads and
// bodies dropped at their deadlines, bodies refused past their limit whatever the encoding,
// connections bounded in all and per client, a full worker queue refused, a stuck stream reader
// dropped, and the plain HTTP/1.1 a client relies on (keep-alive, pipelining, 100-continue,
// HEAD). The routes are the test's own, so a handler can be held at a gate: no test here
// depends on how fast the machine is; every wait is for a condition, bounded only against a
// hang.
#include "server/http/listener.h"

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/http/reply.h"
#include "server/http/router.h"
#include "tests/util/gate.h"
#include "tests/util/raw_socket.h"

namespace uwb::http {
namespace {

using test::RawSocket;
using ::testing::HasSubstr;
using namespace std::chrono_literals;

// A bound against a hang only.
constexpr std::chrono::seconds kLimit{60};

bool WaitFor(const std::function<bool()>& done) {
  const auto deadline = std::chrono::steady_clock::now() + kLimit;
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(5ms);
  }
  return true;
}

std::string Get(const std::string& path, const std::string& extra = "") {
  return absl::StrCat("GET ", path, " HTTP/1.1\r\nHost: t\r\n", extra, "\r\n");
}

class ListenerTest : public ::testing::Test {
 protected:
  ListenerTest() {
    router_.Get("/work", [this](const Request&, Response& res) {
      handled_++;
      ReplyJson(res, 200, "{\"ok\":true}");
    });
    router_.Post("/echo", [this](const Request& req, Response& res) {
      handled_++;
      res.set_content(req.body, "text/plain");
    });
    router_.Get(
        "/healthz", [](const Request&, Response& res) { ReplyJson(res, 200, "{}"); }, true);
    router_.Get("/hold", [this](const Request&, Response& res) {
      gate_->Pass();
      ReplyJson(res, 200, "{\"held\":true}");
    });
    router_.SetAdmit([](const Request& req) -> std::optional<Response> {
      if (req.path != "/secret") return std::nullopt;
      Response res;
      ReplyError(res, absl::UnauthenticatedError("no token"));
      return res;
    });
    router_.Post("/secret", [this](const Request&, Response& res) {
      handled_++;
      ReplyJson(res, 200, "{}");
    });
  }
  ~ListenerTest() override {
    gate_->Open();
    if (listener_) listener_->Stop();
  }

  void Start(ListenerOptions options) {
    auto started = Listener::Start("127.0.0.1", 0, {}, router_, options);
    ASSERT_TRUE(started.ok()) << started.status();
    listener_ = *std::move(started);
  }
  int port() const { return listener_->port(); }
  ListenerStats stats() const { return listener_->stats(); }

  // One request on a connection of its own; the reply's status (0: none before it closed).
  int StatusOf(const std::string& request, std::string* text = nullptr) {
    RawSocket s(port());
    if (!s.Send(request)) return 0;
    s.ReadUntil("\r\n\r\n", kLimit);
    s.ReadUntilClosed(1s);  // the body, where the connection is kept alive
    if (text != nullptr) *text = s.received();
    return s.status();
  }

  Router router_;
  std::unique_ptr<Listener> listener_;
  std::atomic<int> handled_{0};
  std::shared_ptr<test::Gate> gate_ = std::make_shared<test::Gate>();
};

TEST_F(ListenerTest, AHeadThatDripsIsDroppedAtItsDeadline) {
  ListenerOptions options;
  options.header_timeout = 300ms;
  Start(options);
  RawSocket slow(port());
  ASSERT_TRUE(slow.Send("GET /work HTTP/1.1\r\nHost: t\r\n"));
  // One header byte at a time, each well inside any per-read timeout: only a deadline on the
  // whole head ends this.
  std::atomic<bool> dripping{true};
  std::thread drip([&] {
    while (dripping && slow.Send("X")) std::this_thread::sleep_for(20ms);
  });
  EXPECT_TRUE(WaitFor([&] { return stats().dropped_header_timeout == 1; }));
  dripping = false;
  drip.join();
  EXPECT_EQ(handled_, 0);
  EXPECT_TRUE(WaitFor([&] { return stats().connections_open == 0; }));
}

TEST_F(ListenerTest, AConnectionThatSaysNothingIsDroppedAtTheHeadDeadline) {
  ListenerOptions options;
  options.header_timeout = 300ms;
  Start(options);
  RawSocket silent(port());
  EXPECT_TRUE(silent.ReadUntilClosed(kLimit));
  EXPECT_TRUE(WaitFor([&] { return stats().dropped_header_timeout == 1; }));
}

TEST_F(ListenerTest, ManySlowClientsDoNotKeepOthersWaiting) {
  // Deadlines far longer than the test: the slow clients stay for all of it, and the honest
  // requests are answered anyway (a thread-per-connection server answered none of them).
  ListenerOptions options;
  options.header_timeout = 600s;
  options.workers = 2;
  Start(options);
  std::vector<std::unique_ptr<RawSocket>> slow;
  for (int k = 0; k < 60; ++k) {
    slow.push_back(std::make_unique<RawSocket>(port()));
    ASSERT_TRUE(slow.back()->Send("GET /work HTTP/1.1\r\nHost: t\r\nX-Slow: "));
  }
  ASSERT_TRUE(WaitFor([&] { return stats().connections_open == 60; }));
  for (int k = 0; k < 10; ++k) {
    EXPECT_EQ(StatusOf(Get("/work", "Connection: close\r\n")), 200);
    EXPECT_EQ(StatusOf(Get("/healthz", "Connection: close\r\n")), 200);
  }
  EXPECT_EQ(handled_, 10);
  EXPECT_EQ(stats().dropped_header_timeout, 0);
}

TEST_F(ListenerTest, AChunkedBodyIsRefusedAtTheFirstByteOverTheLimit) {
  ListenerOptions options;
  options.max_body_bytes = 64 * 1024;
  Start(options);
  RawSocket s(port());
  ASSERT_TRUE(s.Send("POST /echo HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\n\r\n"));
  const std::string piece(16 * 1024, 'x');
  const std::string chunk = absl::StrCat("4000\r\n", piece, "\r\n");
  // Far more than the limit, if the server took it: it stops reading, so sends start failing.
  for (int k = 0; k < 64 && s.Send(chunk); ++k) {
  }
  s.ReadUntilClosed(kLimit);
  EXPECT_EQ(s.status(), 413);
  EXPECT_THAT(s.received(), HasSubstr("counted after any chunked encoding"));
  EXPECT_EQ(stats().rejected_body_too_large, 1);
  EXPECT_EQ(handled_, 0);
}

TEST_F(ListenerTest, AContentLengthOverTheLimitIsRefusedBeforeTheBody) {
  ListenerOptions options;
  options.max_body_bytes = 1000;
  Start(options);
  EXPECT_EQ(StatusOf("POST /echo HTTP/1.1\r\nHost: t\r\nContent-Length: 1001\r\n\r\n"), 413);
  EXPECT_EQ(StatusOf("POST /echo HTTP/1.1\r\nHost: t\r\nContent-Length: 5\r\n"
                     "Connection: close\r\n\r\nhello"),
            200);
  EXPECT_EQ(handled_, 1);
}

TEST_F(ListenerTest, ABodyThatStopsComingIsDroppedAtItsDeadline) {
  ListenerOptions options;
  options.body_timeout = 300ms;
  Start(options);
  RawSocket s(port());
  ASSERT_TRUE(s.Send("POST /echo HTTP/1.1\r\nHost: t\r\nContent-Length: 1000\r\n\r\n0123456789"));
  EXPECT_TRUE(s.ReadUntilClosed(kLimit));
  // Beast closes the socket when the deadline passes and reports it after: wait for the count.
  EXPECT_TRUE(WaitFor([&] { return stats().dropped_body_timeout == 1; }));
  EXPECT_EQ(handled_, 0);
}

TEST_F(ListenerTest, AHeadOverItsLimitIs431) {
  ListenerOptions options;
  options.max_header_bytes = 4096;
  Start(options);
  EXPECT_EQ(StatusOf(Get("/work", absl::StrCat("X-Big: ", std::string(8000, 'b'), "\r\n"))), 431);
  EXPECT_EQ(stats().rejected_header_too_large, 1);
}

TEST_F(ListenerTest, OneClientAddressGetsItsShareAndNoMore) {
  ListenerOptions options;
  options.max_connections_per_client = 3;
  options.header_timeout = 600s;
  Start(options);
  std::vector<std::unique_ptr<RawSocket>> held;
  for (int k = 0; k < 3; ++k) held.push_back(std::make_unique<RawSocket>(port(), "127.0.0.1"));
  ASSERT_TRUE(WaitFor([&] { return stats().connections_open == 3; }));
  {
    RawSocket over(port(), "127.0.0.1");  // a fourth from the same address
    ASSERT_TRUE(over.ReadUntilClosed(kLimit));
    EXPECT_EQ(over.status(), 503);
    EXPECT_THAT(over.received(), HasSubstr("this client address has its most connections open"));
  }
  EXPECT_EQ(stats().refused_client_limit, 1);
  // Another client is served while the first holds its share.
  {
    RawSocket other(port(), "127.0.0.2");
    ASSERT_TRUE(other.Send(Get("/work", "Connection: close\r\n")));
    ASSERT_TRUE(other.ReadUntilClosed(kLimit));
    EXPECT_EQ(other.status(), 200);
  }
  // A slot freed is a slot taken again.
  held.erase(held.begin());
  ASSERT_TRUE(WaitFor([&] { return stats().connections_open == 2; }));
  EXPECT_EQ(StatusOf(Get("/work", "Connection: close\r\n")), 200);
}

TEST_F(ListenerTest, AtTheLimitTheLongestWaitingConnectionMakesRoomForANewOne) {
  ListenerOptions options;
  options.max_connections = 3;
  options.header_timeout = 600s;
  Start(options);
  // Three slow clients, each from an address of its own, fill the listener; the first came first.
  RawSocket first(port(), "127.0.0.2");
  ASSERT_TRUE(WaitFor([&] { return stats().connections_open == 1; }));
  RawSocket second(port(), "127.0.0.3"), third(port(), "127.0.0.4");
  ASSERT_TRUE(WaitFor([&] { return stats().connections_open == 3; }));
  // A prompt client is served, and the connection that waited longest was closed for it.
  EXPECT_EQ(StatusOf(Get("/work", "Connection: close\r\n")), 200);
  EXPECT_EQ(stats().dropped_overload, 1);
  EXPECT_TRUE(first.ReadUntilClosed(kLimit));
  EXPECT_EQ(stats().refused_connection_limit, 0);
}

TEST_F(ListenerTest, AtTheLimitWithEveryConnectionBusyANewOneIsRefused) {
  ListenerOptions options;
  options.max_connections = 2;
  options.workers = 2;
  Start(options);
  test::OpenOnExit open(*gate_);
  RawSocket a(port()), b(port());
  ASSERT_TRUE(a.Send(Get("/hold", "Connection: close\r\n")));
  ASSERT_TRUE(b.Send(Get("/hold", "Connection: close\r\n")));
  ASSERT_TRUE(gate_->WaitArrived(2));  // both connections are in a request: none waits
  RawSocket over(port(), "127.0.0.2");
  ASSERT_TRUE(over.ReadUntilClosed(kLimit));
  EXPECT_EQ(over.status(), 503);
  EXPECT_THAT(over.received(), HasSubstr("the HTTP listener has its most connections open"));
  EXPECT_EQ(stats().refused_connection_limit, 1);
  EXPECT_EQ(stats().dropped_overload, 0);
  gate_->Open();
  ASSERT_TRUE(a.ReadUntilClosed(kLimit));
  EXPECT_EQ(a.status(), 200);
}

TEST_F(ListenerTest, AFullWorkerQueueIsRefusedAtOnceWithRetryAfter) {
  ListenerOptions options;
  options.workers = 1;
  options.max_queued = 1;
  Start(options);
  test::OpenOnExit open(*gate_);
  RawSocket held(port());
  ASSERT_TRUE(held.Send(Get("/hold", "Connection: close\r\n")));
  ASSERT_TRUE(gate_->WaitArrived(1));  // the one worker is held
  RawSocket b(port()), c(port());
  ASSERT_TRUE(b.Send(Get("/work", "Connection: close\r\n")));
  ASSERT_TRUE(c.Send(Get("/work", "Connection: close\r\n")));
  // One of the two waits in the queue, the other finds it full: which is which depends on which
  // the network thread reads first.
  RawSocket* refused = nullptr;
  ASSERT_TRUE(WaitFor([&] {
    b.ReadUntil("\r\n\r\n", 10ms);
    c.ReadUntil("\r\n\r\n", 10ms);
    refused = b.status() != 0 ? &b : c.status() != 0 ? &c : nullptr;
    return refused != nullptr;
  }));
  EXPECT_EQ(refused->status(), 503);
  EXPECT_THAT(refused->received(), HasSubstr("Retry-After: 1"));
  EXPECT_EQ(stats().rejected_busy, 1);
  gate_->Open();
  RawSocket& queued = refused == &b ? c : b;
  queued.ReadUntilClosed(kLimit);
  EXPECT_EQ(queued.status(), 200);
  held.ReadUntilClosed(kLimit);
  EXPECT_EQ(held.status(), 200);
}

TEST_F(ListenerTest, AStreamReaderThatStopsReadingIsDroppedAtTheWriteTimeout) {
  auto ended = std::make_shared<std::atomic<int>>(0);  // 1: complete, 2: the client went away
  router_.Get("/stream", [ended](const Request&, Response& res) {
    res.content_type = "text/event-stream";
    res.stream = StreamedBody{[](std::string& out) {
                                out.assign(64 * 1024, 'e');
                                return true;  // never ends on its own
                              },
                              [ended](bool complete) { *ended = complete ? 1 : 2; }};
  });
  ListenerOptions options;
  options.write_timeout = 300ms;
  options.socket_send_buffer_bytes = 4096;
  Start(options);
  RawSocket stuck(port(), "127.0.0.1", 4096);
  ASSERT_TRUE(stuck.Send(Get("/stream")));  // and never reads
  EXPECT_TRUE(WaitFor([&] { return *ended != 0; }));
  EXPECT_EQ(*ended, 2);
  EXPECT_EQ(stats().dropped_write_timeout, 1);
  EXPECT_TRUE(WaitFor([&] { return stats().connections_open == 0; }));
}

TEST_F(ListenerTest, AStreamIsSentChunkedAndEndsWithTheLastChunk) {
  router_.Get("/three", [](const Request&, Response& res) {
    auto left = std::make_shared<int>(3);
    res.content_type = "text/event-stream";
    res.stream = StreamedBody{[left](std::string& out) {
                                out = absl::StrCat("data: ", *left, "\n\n");
                                return --*left > 0;
                              },
                              [](bool) {}};
  });
  Start(ListenerOptions());
  RawSocket s(port());
  ASSERT_TRUE(s.Send(Get("/three")));
  ASSERT_TRUE(s.ReadUntilClosed(kLimit));
  EXPECT_EQ(s.status(), 200);
  EXPECT_THAT(s.received(), HasSubstr("Transfer-Encoding: chunked"));
  EXPECT_THAT(s.received(), HasSubstr("data: 3\n\n"));
  EXPECT_THAT(s.received(), HasSubstr("data: 1\n\n\r\n0\r\n\r\n"));
}

TEST_F(ListenerTest, KeptAliveConnectionsTakePipelinedRequestsInOrder) {
  Start(ListenerOptions());
  RawSocket s(port());
  ASSERT_TRUE(
      s.Send(absl::StrCat("POST /echo HTTP/1.1\r\nHost: t\r\nContent-Length: 5\r\n\r\nfirst",
                          "POST /echo HTTP/1.1\r\nHost: t\r\nContent-Length: 6\r\n\r\nsecond",
                          Get("/work", "Connection: close\r\n"))));
  ASSERT_TRUE(s.ReadUntilClosed(kLimit));
  const std::string& text = s.received();
  const size_t first = text.find("first"), second = text.find("second"),
               third = text.find("{\"ok\":true}");
  ASSERT_NE(first, std::string::npos);
  ASSERT_NE(second, std::string::npos);
  ASSERT_NE(third, std::string::npos);
  EXPECT_LT(first, second);
  EXPECT_LT(second, third);
}

TEST_F(ListenerTest, ExpectContinueIsAnsweredBeforeTheBody) {
  Start(ListenerOptions());
  RawSocket s(port());
  ASSERT_TRUE(
      s.Send("POST /echo HTTP/1.1\r\nHost: t\r\nContent-Length: 5\r\nExpect: "
             "100-continue\r\nConnection: close\r\n\r\n"));
  ASSERT_TRUE(s.ReadUntil("HTTP/1.1 100 Continue\r\n\r\n", kLimit));
  ASSERT_TRUE(s.Send("hello"));
  ASSERT_TRUE(s.ReadUntilClosed(kLimit));
  EXPECT_THAT(s.received(), HasSubstr("HTTP/1.1 200 OK"));
  EXPECT_THAT(s.received(), HasSubstr("\r\n\r\nhello"));
}

TEST_F(ListenerTest, AdmitAnswersOnTheHeadAloneAndNoWorkerRuns) {
  Start(ListenerOptions());
  RawSocket s(port());
  // The body is announced and never sent: the answer cannot have waited for it.
  ASSERT_TRUE(s.Send("POST /secret HTTP/1.1\r\nHost: t\r\nContent-Length: 100000\r\n\r\n"));
  ASSERT_TRUE(s.ReadUntilClosed(kLimit));
  EXPECT_EQ(s.status(), 401);
  EXPECT_THAT(s.received(), HasSubstr("Connection: close"));
  EXPECT_EQ(handled_, 0);
}

TEST_F(ListenerTest, MalformedRequestsGet400NamingWhatIsWrong) {
  Start(ListenerOptions());
  std::string text;
  EXPECT_EQ(StatusOf("NOT HTTP AT ALL\r\n\r\n", &text), 400);
  EXPECT_EQ(StatusOf(Get("/work%zz"), &text), 400);
  EXPECT_THAT(text, HasSubstr("malformed percent escape"));
  EXPECT_EQ(StatusOf(Get("/work%00"), &text), 400);
  EXPECT_EQ(StatusOf(Get("http://t/work"), &text), 400);
  EXPECT_THAT(text, HasSubstr("is not a path"));
  // Ids and values become protobuf strings, which must be UTF-8.
  EXPECT_EQ(StatusOf(Get("/work%ff%fe"), &text), 400);
  EXPECT_THAT(text, HasSubstr("is not UTF-8 once its escapes are decoded"));
  EXPECT_EQ(StatusOf(Get("/work?tag_id=%c3"), &text), 400);
  EXPECT_THAT(text, HasSubstr("query parameter 'tag_id="));
  EXPECT_EQ(StatusOf(Get("/work?tag_id=%c3%a9"), &text), 200);  // é is UTF-8
  EXPECT_EQ(stats().rejected_malformed, 6);
  EXPECT_EQ(handled_, 1);
}

TEST_F(ListenerTest, UnknownRoutesAre404AndOtherMethods405) {
  Start(ListenerOptions());
  std::string text;
  EXPECT_EQ(StatusOf(Get("/nowhere", "Connection: close\r\n"), &text), 404);
  EXPECT_THAT(text, HasSubstr("no resource GET /nowhere"));
  EXPECT_EQ(StatusOf("DELETE /work HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n", &text), 405);
  EXPECT_THAT(text, HasSubstr("Allow: GET"));
}

TEST_F(ListenerTest, HeadSendsTheHeadersOfAGetWithoutItsBody) {
  Start(ListenerOptions());
  RawSocket s(port());
  ASSERT_TRUE(s.Send("HEAD /work HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n"));
  ASSERT_TRUE(s.ReadUntilClosed(kLimit));
  EXPECT_EQ(s.status(), 200);
  EXPECT_THAT(s.received(), HasSubstr("Content-Length: 11"));
  EXPECT_EQ(s.received().substr(s.received().find("\r\n\r\n") + 4), "");
}

TEST_F(ListenerTest, StopClosesSlowConnectionsAndWaitsForRunningStreams) {
  auto stop = std::make_shared<std::atomic<bool>>(false);
  auto ended = std::make_shared<std::atomic<bool>>(false);
  router_.Get("/forever", [stop, ended](const Request&, Response& res) {
    res.stream = StreamedBody{[stop](std::string& out) {
                                std::this_thread::sleep_for(5ms);
                                out = ": keepalive\n\n";
                                return !*stop;
                              },
                              [ended](bool) { *ended = true; }};
  });
  ListenerOptions options;
  options.header_timeout = 600s;
  Start(options);
  RawSocket slow(port()), reader(port());
  ASSERT_TRUE(slow.Send("GET /work HTTP/1.1\r\n"));
  ASSERT_TRUE(reader.Send(Get("/forever")));
  ASSERT_TRUE(reader.ReadUntil(": keepalive", kLimit));
  *stop = true;  // what stopping the feed hub does for the server's feeds
  listener_->Stop();
  EXPECT_TRUE(*ended);
  EXPECT_TRUE(slow.ReadUntilClosed(kLimit));
  EXPECT_TRUE(reader.ReadUntilClosed(kLimit));
}

}  // namespace
}  // namespace uwb::http
