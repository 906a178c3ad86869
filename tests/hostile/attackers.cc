#include "tests/hostile/attackers.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <functional>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "uwb/v1/calibration.pb.h"
#include "uwb/v1/fleet.pb.h"
#include "uwb/v1/ingest.grpc.pb.h"
#include "uwb/v1/positioning.pb.h"
#include "uwb/v1/zones.pb.h"

namespace uwb::hostile {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using std::chrono::seconds;

// A TCP connection to 127.0.0.1:`port` from `source`; -1 when refused. `nonblocking` connects
// without waiting (a storm opens many at once); the socket then stays non-blocking.
int Connect(int port, const char* source, bool nonblocking = false) {
  const int fd = socket(AF_INET, SOCK_STREAM | (nonblocking ? SOCK_NONBLOCK : 0), 0);
  if (fd < 0) return -1;
  sockaddr_in from{};
  from.sin_family = AF_INET;
  inet_pton(AF_INET, source, &from.sin_addr);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(port));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (bind(fd, reinterpret_cast<sockaddr*>(&from), sizeof from) != 0) {
    close(fd);
    return -1;
  }
  if (connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to) != 0 && errno != EINPROGRESS) {
    close(fd);
    return -1;
  }
  if (!nonblocking) {
    // Bounds every blocking send and receive: a server that stops reading cannot hang it.
    timeval t{5, 0};
    setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &t, sizeof t);
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &t, sizeof t);
  }
  return fd;
}

bool SendAll(int fd, const std::string& bytes) {
  size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t n = send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) return false;
    sent += static_cast<size_t>(n);
  }
  return true;
}

// Reads until the server closes, the receive timeout passes, or `cap` bytes came.
std::string ReadReply(int fd, size_t cap = 1 << 20) {
  std::string out;
  char buffer[16384];
  while (out.size() < cap) {
    const ssize_t n = recv(fd, buffer, sizeof buffer, 0);
    if (n <= 0) break;
    out.append(buffer, static_cast<size_t>(n));
  }
  return out;
}

std::string StatusOf(const std::string& reply) {
  if (reply.rfind("HTTP/1.", 0) != 0 || reply.size() < 12) return "no_status";
  return reply.substr(9, 3);
}

// Connections that each send a head (or a head and the start of a body) and then a few bytes
// every `period`, keeping the server waiting for the rest: slowloris, and slow bodies. A
// connection the server drops is opened again at once.
class Drip : public Attacker {
 public:
  Drip(std::string name, int port, const char* source, int connections, std::string opening,
       std::string drip, milliseconds period)
      : Attacker(std::move(name)),
        port_(port),
        source_(source),
        connections_(connections),
        opening_(std::move(opening)),
        drip_(std::move(drip)),
        period_(period) {}
  ~Drip() override {
    Stop();
    for (int fd : fds_) {
      if (fd >= 0) close(fd);
    }
  }

 protected:
  void Run() override {
    fds_.assign(static_cast<size_t>(connections_), -1);
    auto last_drip = Clock::now();
    while (!stopping()) {
      for (int& fd : fds_) {
        if (fd >= 0) continue;
        fd = Connect(port_, source_);
        if (fd < 0) {
          Count("connect_failed");
        } else if (!SendAll(fd, opening_)) {
          Count("send_failed");
          close(fd);
          fd = -1;
        } else {
          Count("opened");
        }
      }
      std::vector<pollfd> polls;
      for (int fd : fds_) polls.push_back({fd, POLLIN, 0});
      poll(polls.data(), polls.size(), 100);
      for (size_t k = 0; k < polls.size(); ++k) {
        if (fds_[k] < 0 || (polls[k].revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
        char buffer[4096];
        const ssize_t n = recv(fds_[k], buffer, sizeof buffer, MSG_DONTWAIT);
        if (n > 0) {
          Count(absl::StrCat("answered_", StatusOf(std::string(buffer, n))));
        } else {
          Count("dropped_by_server");
        }
        close(fds_[k]);
        fds_[k] = -1;
      }
      if (Clock::now() - last_drip >= period_) {
        last_drip = Clock::now();
        for (int& fd : fds_) {
          if (fd >= 0 && !SendAll(fd, drip_)) {
            Count("dropped_by_server");
            close(fd);
            fd = -1;
          }
        }
      }
    }
  }

 private:
  const int port_;
  const char* source_;
  const int connections_;
  const std::string opening_, drip_;
  const milliseconds period_;
  std::vector<int> fds_;
};

// Chunked request bodies sent as fast as the server takes them, without a token (refused on
// the head) and with one (refused at the body limit), one connection after another.
class ChunkedFlood : public Attacker {
 public:
  ChunkedFlood(const Targets& t) : Attacker("chunked_flood"), t_(t) {}
  ~ChunkedFlood() override { Stop(); }

 protected:
  void Run() override {
    const std::string chunk = absl::StrCat("4000\r\n", std::string(0x4000, 'z'), "\r\n");
    for (int k = 0; !stopping(); ++k) {
      const int fd = Connect(t_.http_port, "127.0.0.4");
      if (fd < 0) {
        Count("connect_failed");
        Pause(milliseconds(100));
        continue;
      }
      const std::string auth =
          k % 2 == 0 ? "" : absl::StrCat("Authorization: Bearer ", t_.operator_token, "\r\n");
      SendAll(fd, absl::StrCat("POST /api/v1/devices HTTP/1.1\r\nHost: x\r\n", auth,
                               "Content-Type: application/json\r\nTransfer-Encoding: "
                               "chunked\r\n\r\n"));
      // Up to 8 MiB; the server stops reading long before.
      for (int sent = 0; sent < 512 && !stopping() && SendAll(fd, chunk); ++sent) {
      }
      Count(absl::StrCat(auth.empty() ? "no_token_" : "token_", StatusOf(ReadReply(fd))));
      close(fd);
    }
  }

 private:
  const Targets t_;
};

// Bursts of connections, as many as the attacker can open at once, to the gRPC and the HTTP
// port, held a while and dropped: the server runs out of descriptors (the hostile program
// starts it with a limit of 1024) and must keep accepting honest clients afterwards.
class ConnectionStorm : public Attacker {
 public:
  ConnectionStorm(const Targets& t) : Attacker("connection_storm"), t_(t) {}
  ~ConnectionStorm() override { Stop(); }

 protected:
  void Run() override {
    while (!stopping()) {
      std::vector<int> fds;
      for (int k = 0; k < 1500 && !stopping(); ++k) {
        const int fd = Connect(t_.grpc_port, "127.0.0.5", true);
        if (fd < 0) {
          Count("grpc_connect_failed");
          break;
        }
        fds.push_back(fd);
      }
      for (int k = 0; k < 400 && !stopping(); ++k) {
        const int fd = Connect(t_.http_port, "127.0.0.5", true);
        if (fd < 0) {
          Count("http_connect_failed");
          break;
        }
        fds.push_back(fd);
      }
      Count("opened", static_cast<int64_t>(fds.size()));
      Pause(seconds(3));
      for (int fd : fds) close(fd);
      Pause(seconds(3));
    }
  }

 private:
  const Targets t_;
};

// Requests no conforming client sends, each on a connection of its own, to both ports.
class Malformed : public Attacker {
 public:
  Malformed(const Targets& t) : Attacker("malformed"), t_(t) {}
  ~Malformed() override { Stop(); }

 protected:
  void Run() override {
    const std::string token = absl::StrCat("Bearer ", t_.viewer_token);
    const std::vector<std::string> http = {
        "GET /api/v1/devices HTTP/1.1\r\nAuthorization: Bearer t\xc3\xa9st\r\n\r\n",
        "GET /api/v1/devices HTTP/1.1\r\nAuthorization: Bearer \x01\x02\r\n\r\n",
        "GET /api/v1/positions HTTP/1.1\r\nAuthorization: \xff\xfe\r\n\r\n",
        absl::StrCat("GET /api/v1/devices/%ff%fe HTTP/1.1\r\nAuthorization: ", token, "\r\n\r\n"),
        absl::StrCat("GET /api/v1/positions/%zz HTTP/1.1\r\nAuthorization: ", token, "\r\n\r\n"),
        absl::StrCat("GET /api/v1/zones?limit=%00 HTTP/1.1\r\nAuthorization: ", token, "\r\n\r\n"),
        absl::StrCat("GET /api/v1/positions/T0/track?from=\xff&from=1 HTTP/1.1\r\nAuthorization: ",
                     token, "\r\n\r\n"),
        absl::StrCat("GET /api/v1/devices HTTP/1.1\r\nX-Big: ", std::string(40000, 'b'),
                     "\r\n\r\n"),
        "GARBAGE\r\n\r\n",
        "GET http://evil/api/v1/devices HTTP/1.1\r\n\r\n",
        "GET /api/v1/devices HTTP/9.9\r\n\r\n",
        "POST /api/v1/devices HTTP/1.1\r\nContent-Length: -5\r\n\r\n",
        "POST /api/v1/devices HTTP/1.1\r\nContent-Length: 5\r\nContent-Length: 6\r\n\r\nhello",
        absl::StrCat("POST /api/v1/devices HTTP/1.1\r\nAuthorization: ", token,
                     "\r\nContent-Length: 4\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n"),
        absl::StrCat("POST /api/v1/zones HTTP/1.1\r\nAuthorization: ", token,
                     "\r\nTransfer-Encoding: chunked\r\n\r\nfffffffffffffffff\r\n"),
        absl::StrCat("POST /api/v1/zones HTTP/1.1\r\nAuthorization: Bearer ", t_.operator_token,
                     "\r\nContent-Length: 9\r\n\r\n{\"id\":\xff}"),
        std::string("GET /\0/ HTTP/1.1\r\n\r\n", 21),
    };
    const std::vector<std::string> grpc = {
        "GET / HTTP/1.1\r\nHost: x\r\n\r\n",
        "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + std::string(64, '\xff'),
        "PRI * HTTP/2.0\r\n",
        std::string(4096, '\0'),
    };
    for (size_t k = 0; !stopping(); ++k) {
      const bool to_grpc = k % 5 == 4;
      const std::string& request = to_grpc ? grpc[k / 5 % grpc.size()] : http[k % http.size()];
      const int fd = Connect(to_grpc ? t_.grpc_port : t_.http_port, "127.0.0.6");
      if (fd < 0) {
        Count("connect_failed");
        Pause(milliseconds(100));
        continue;
      }
      SendAll(fd, request);
      const std::string reply = ReadReply(fd, 65536);
      close(fd);
      Count(to_grpc ? (reply.empty() ? "grpc_closed" : "grpc_answered")
                    : absl::StrCat("http_", StatusOf(reply)));
      Pause(milliseconds(20));
    }
  }

 private:
  const Targets t_;
};

// Every list and track route asked for far more than its maximum, with a valid token; the
// replies' sizes and item counts are recorded (the program checks them against the maxima).
class HugeLists : public Attacker {
 public:
  HugeLists(const Targets& t) : Attacker("huge_lists"), t_(t) {}
  ~HugeLists() override { Stop(); }

 protected:
  void Run() override {
    struct Route {
      std::string name, target;
      std::function<int(const std::string& json)> items;  // -1: not parsed
    };
    const auto count = [](auto message, auto size) {
      return [message, size](const std::string& json) mutable {
        google::protobuf::util::JsonParseOptions options;
        options.ignore_unknown_fields = true;
        if (!google::protobuf::util::JsonStringToMessage(json, &message, options).ok()) return -1;
        return size(message);
      };
    };
    const std::vector<Route> routes = {
        {"zones", "/api/v1/zones?limit=1000000000",
         count(v1::ListZonesResponse(), [](auto& m) { return m.zones_size(); })},
        {"track", absl::StrCat("/api/v1/positions/", t_.tag_with_track, "/track?limit=1000000000"),
         count(v1::GetTrackResponse(), [](auto& m) { return m.positions_size(); })},
        {"devices", "/api/v1/devices",
         count(v1::ListDevicesResponse(), [](auto& m) { return m.devices_size(); })},
        {"jobs", "/api/v1/calibration/jobs?limit=2147483647",
         count(v1::ListJobsResponse(), [](auto& m) { return m.jobs_size(); })},
        {"zone_events", "/api/v1/zone-events?limit=1000000000",
         count(v1::ListZoneEventsResponse(), [](auto& m) { return m.events_size(); })},
        {"positions", "/api/v1/positions",
         count(v1::ListLatestResponse(), [](auto& m) { return m.positions_size(); })},
    };
    for (size_t k = 0; !stopping(); ++k) {
      const Route& route = routes[k % routes.size()];
      const int fd = Connect(t_.http_port, "127.0.0.7");
      if (fd < 0) {
        Count("connect_failed");
        Pause(milliseconds(100));
        continue;
      }
      SendAll(fd,
              absl::StrCat("GET ", route.target, " HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer ",
                           t_.viewer_token, "\r\nConnection: close\r\n\r\n"));
      const std::string reply = ReadReply(fd, 512 << 20);
      close(fd);
      const std::string status = StatusOf(reply);
      Count(absl::StrCat(route.name, "_", status));
      const size_t body = reply.find("\r\n\r\n");
      if (status == "200" && body != std::string::npos) {
        Largest(absl::StrCat(route.name, "_bytes"), static_cast<int64_t>(reply.size() - body - 4));
        Largest(absl::StrCat(route.name, "_items"), route.items(reply.substr(body + 4)));
      }
      Pause(milliseconds(50));
    }
  }

 private:
  const Targets t_;
};

// One gateway token opening far more ingest streams than its share and leaving them idle: the
// server must refuse those past the share (RESOURCE_EXHAUSTED) and keep serving the others.
class StreamHoarder : public Attacker {
 public:
  StreamHoarder(const Targets& t) : Attacker("stream_hoarder"), t_(t) {}
  ~StreamHoarder() override { Stop(); }

 protected:
  void Run() override {
    grpc::ChannelArguments args;
    args.SetInt("grpc.use_local_subchannel_pool", 1);
    auto channel = grpc::CreateCustomChannel(absl::StrCat("127.0.0.1:", t_.grpc_port),
                                             grpc::InsecureChannelCredentials(), args);
    auto stub = v1::Ingest::NewStub(channel);
    std::vector<std::thread> streams;
    for (int k = 0; k < kStreams; ++k) {
      streams.emplace_back([this, &stub] {
        while (!stopping()) {
          auto context = std::make_shared<grpc::ClientContext>();
          context->AddMetadata("authorization", absl::StrCat("Bearer ", t_.hoarder_token));
          {
            std::lock_guard lock(mu_);
            contexts_.push_back(context);
          }
          if (stopping()) context->TryCancel();  // Interrupt may have run before the push
          auto stream = stub->StreamSamples(context.get());
          v1::BatchAck ack;
          while (stream->Read(&ack)) {
          }
          const grpc::Status status = stream->Finish();
          {
            std::lock_guard lock(mu_);
            std::erase(contexts_, context);
          }
          Count(absl::StrCat("ended_", grpc::StatusCode(status.error_code())));
          Pause(seconds(1));
        }
      });
    }
    for (std::thread& t : streams) t.join();
  }
  void Interrupt() override {
    std::lock_guard lock(mu_);
    for (const auto& context : contexts_) context->TryCancel();
  }

 private:
  static constexpr int kStreams = 100;
  const Targets t_;
  std::mutex mu_;
  std::vector<std::shared_ptr<grpc::ClientContext>> contexts_;
};

}  // namespace

Attacker::~Attacker() = default;

void Attacker::Start() {
  thread_ = std::thread([this] {
    Run();
    done_ = true;
  });
}

void Attacker::Stop() {
  stop_ = true;
  if (!thread_.joinable()) return;
  // What Run blocks on (the hoarder's streams) ends only when cancelled: cancel until it is done.
  while (!done_) {
    Interrupt();
    std::this_thread::sleep_for(milliseconds(50));
  }
  thread_.join();
}

std::map<std::string, int64_t> Attacker::outcomes() const {
  std::lock_guard lock(mu_);
  return outcomes_;
}

std::map<std::string, int64_t> Attacker::largest_replies() const {
  std::lock_guard lock(mu_);
  return largest_;
}

void Attacker::Count(const std::string& outcome, int64_t n) {
  std::lock_guard lock(mu_);
  outcomes_[outcome] += n;
}

void Attacker::Largest(const std::string& route, int64_t bytes) {
  std::lock_guard lock(mu_);
  int64_t& largest = largest_[route];
  largest = std::max(largest, bytes);
}

bool Attacker::Pause(milliseconds duration) const {
  const auto until = Clock::now() + duration;
  while (!stop_) {
    if (Clock::now() >= until) return true;
    std::this_thread::sleep_for(std::min<Clock::duration>(until - Clock::now(), milliseconds(50)));
  }
  return false;
}

std::vector<std::unique_ptr<Attacker>> MakeAttackers(const Targets& t) {
  std::vector<std::unique_ptr<Attacker>> all;
  // 200 slowloris heads: more than one address's share (128), each dripping a header line a
  // second; and 20 bodies (with a token, so that the body is read) dripping 10 bytes a second.
  all.push_back(std::make_unique<Drip>("slowloris", t.http_port, "127.0.0.2", 200,
                                       "GET /api/v1/positions HTTP/1.1\r\nHost: x\r\n",
                                       "X-Drip: 1\r\n", seconds(1)));
  all.push_back(std::make_unique<Drip>(
      "slow_body", t.http_port, "127.0.0.3", 20,
      absl::StrCat("POST /api/v1/zones HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer ",
                   t.viewer_token, "\r\nContent-Length: 100000\r\n\r\n{\"id\":\""),
      "aaaaaaaaaa", seconds(1)));
  all.push_back(std::make_unique<ChunkedFlood>(t));
  all.push_back(std::make_unique<ConnectionStorm>(t));
  all.push_back(std::make_unique<Malformed>(t));
  all.push_back(std::make_unique<HugeLists>(t));
  all.push_back(std::make_unique<StreamHoarder>(t));
  return all;
}

}  // namespace uwb::hostile
