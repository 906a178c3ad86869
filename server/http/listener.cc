#include "server/http/listener.h"

#include <malloc.h>

#include <atomic>
#include <condition_variable>
#include <future>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <type_traits>

#include "absl/strings/str_cat.h"
#include "boost/asio.hpp"
#include "boost/asio/ssl.hpp"
#include "boost/beast/core.hpp"
#include "boost/beast/http.hpp"
#include "boost/beast/ssl.hpp"
#include "server/http/reply.h"
#include "server/http/worker_pool.h"
#include "server/util/log.h"
#include "server/util/rate_limiter.h"
#include "server/util/thread_name.h"

namespace uwb::http {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
using tcp = net::ip::tcp;

namespace {

// How much of an unread request a connection closed after its reply still takes in, and for how
// long, so that the kernel does not answer the unread bytes with a reset that destroys the reply
// before the client read it (a refused body, a 401 before the body).
constexpr size_t kLingerBytes = 1 << 20;
constexpr std::chrono::seconds kLingerTime{2};
constexpr size_t kTrimAfterBytes = 1 << 20;

struct Counters {
  std::atomic<int64_t> open{0}, total{0}, refused_connection_limit{0}, refused_client_limit{0},
      header_timeout{0}, body_timeout{0}, write_timeout{0}, overload{0}, header_too_large{0},
      body_too_large{0}, malformed{0}, busy{0};
};

class SessionBase {
 public:
  virtual ~SessionBase() = default;
  virtual void Close() = 0;  // network thread
  // Since when the connection waits for a request (a new one, an idle keep-alive, a head still
  // arriving); nullopt while a request is read, handled or answered. Network thread.
  virtual std::optional<std::chrono::steady_clock::time_point> waiting_since() const = 0;
};

}  // namespace

struct Listener::State {
  State(const Router& r, const ListenerOptions& o)
      : router(r),
        options(o),
        pool(o.workers, o.max_queued),
        work(net::make_work_guard(io)),
        drops(std::chrono::seconds(10)) {}

  void Accept();
  void OnAccepted(tcp::socket socket);
  void Forget(uint64_t id, const std::string& address);
  // At the connection limit: closes the connection that has waited longest for a request (a
  // slow or idle one), so that a new one is served; false when every connection is busy.
  bool EvictLongestWaiting();
  void LogDrop(const char* reason, const std::string& peer);
  void FeedStarted();
  void FeedEnded();

  const Router& router;
  const ListenerOptions options;
  net::io_context io{1};
  std::optional<net::ssl::context> tls;
  tcp::acceptor acceptor{io};
  net::steady_timer accept_retry{io};
  WorkerPool pool;
  net::executor_work_guard<net::io_context::executor_type> work;
  Counters counters;
  LogRateLimiter drops;
  int port = 0;
  std::thread network;
  bool stopped = false;  // Start/Stop's thread

  // The network thread's own.
  bool stopping = false;
  uint64_t next_id = 1;
  std::map<uint64_t, std::weak_ptr<SessionBase>> sessions;
  std::map<std::string, int> per_client;

  // Threads of streamed bodies; Stop waits for them.
  std::mutex feeds_mutex;
  std::condition_variable feeds_ended;
  int feeds_running = 0;
};

namespace {

using State = Listener::State;

bool IsTimeout(const beast::error_code& ec) { return ec == beast::error::timeout; }

// The client went away or the listener closed the connection: nothing to answer.
bool IsGone(const beast::error_code& ec) {
  return ec == bhttp::error::end_of_stream || ec == net::error::eof ||
         ec == net::error::connection_reset || ec == net::error::operation_aborted ||
         ec == net::error::broken_pipe || ec == net::ssl::error::stream_truncated ||
         ec == bhttp::error::partial_message;
}

// What a parse error means to the client that sent the request.
std::string WhyNotHttp(const beast::error_code& ec) {
  std::string why = ec.message();
  if (ec == bhttp::error::bad_value) {
    why = "a header value holds a byte HTTP does not allow (a control character other than TAB)";
  } else if (ec == bhttp::error::bad_field) {
    why = "a header name holds a character HTTP does not allow";
  } else if (ec == bhttp::error::bad_method || ec == bhttp::error::bad_target ||
             ec == bhttp::error::bad_version) {
    why = "the request line is not METHOD /path HTTP/1.1";
  } else if (ec == bhttp::error::bad_chunk || ec == bhttp::error::bad_chunk_extension) {
    why = "the chunked body's framing is broken";
  } else if (ec == bhttp::error::bad_content_length) {
    why = "Content-Length is not one decimal length";
  }
  return absl::StrCat("the request is not valid HTTP/1.1: ", why);
}

Response ErrorResponse(int http_status, const absl::Status& status) {
  Response res;
  ReplyError(res, status);
  res.status = http_status;
  return res;
}

template <class Stream>
class Session : public SessionBase, public std::enable_shared_from_this<Session<Stream>> {
 public:
  static constexpr bool kTls = !std::is_same_v<Stream, beast::tcp_stream>;

  Session(State& state, Stream stream, std::string address, int port, uint64_t id)
      : state_(state),
        stream_(std::move(stream)),
        address_(std::move(address)),
        peer_(absl::StrCat(address_, ":", port)),
        port_(port),
        id_(id) {}

  std::optional<std::chrono::steady_clock::time_point> waiting_since() const override {
    return waiting_since_;
  }

  void Start() {
    waiting_since_ = std::chrono::steady_clock::now();
    if constexpr (kTls) {
      Tcp().expires_after(state_.options.header_timeout);
      stream_.async_handshake(net::ssl::stream_base::server,
                              [self = this->shared_from_this()](beast::error_code ec) {
                                if (!ec) return self->WaitForRequest();
                                if (IsTimeout(ec))
                                  self->Dropped(&Counters::header_timeout, "header_timeout");
                                self->Finish();
                              });
    } else {
      WaitForRequest();
    }
  }

  void Close() override {
    if (closed_) return;
    beast::error_code ignored;
    Tcp().socket().cancel(ignored);
    Finish();
  }

 private:
  beast::tcp_stream& Tcp() { return beast::get_lowest_layer(stream_); }

  // Waits for the first byte of the next request: a new connection for header_timeout, a kept
  // alive one for keep_alive (then it is closed, as idle).
  void WaitForRequest() {
    if (closed_) return;
    waiting_since_ = std::chrono::steady_clock::now();
    if (buffer_.size() > 0) return ReadHead();  // pipelined: the next request is here
    Tcp().expires_after(requests_ == 0 ? state_.options.header_timeout : state_.options.keep_alive);
    stream_.async_read_some(buffer_.prepare(4096),
                            [self = this->shared_from_this()](beast::error_code ec, size_t n) {
                              if (ec) {
                                if (IsTimeout(ec) && self->requests_ == 0) {
                                  self->Dropped(&Counters::header_timeout, "header_timeout");
                                }
                                return self->Finish();
                              }
                              self->buffer_.commit(n);
                              self->ReadHead();
                            });
  }

  void ReadHead() {
    parser_.emplace();
    parser_->header_limit(static_cast<uint32_t>(state_.options.max_header_bytes));
    parser_->body_limit(state_.options.max_body_bytes);
    Tcp().expires_after(state_.options.header_timeout);
    bhttp::async_read_header(stream_, buffer_, *parser_,
                             [self = this->shared_from_this()](beast::error_code ec, size_t) {
                               if (ec) return self->ReadFailed(ec, false);
                               self->OnHead();
                             });
  }

  void OnHead() {
    waiting_since_.reset();
    ++requests_;
    const auto& head = parser_->get();
    request_ = std::make_shared<Request>();
    request_->method = std::string(head.method_string());
    request_->target = std::string(head.target());
    for (const auto& field : head) {
      request_->headers.emplace_back(std::string(field.name_string()), std::string(field.value()));
    }
    request_->remote_addr = address_;
    request_->remote_port = port_;
    version_ = head.version();
    keep_alive_ = head.keep_alive();
    absl::StatusOr<Target> target = ParseTarget(request_->target);
    if (!target.ok()) {
      state_.counters.malformed++;
      return Reply(ErrorResponse(400, target.status()), true);
    }
    request_->path = std::move(target->path);
    request_->params = std::move(target->params);
    if (std::optional<Response> refused = state_.router.Admit(*request_)) {
      return Reply(*std::move(refused), true);  // its body, if any, is never read
    }
    if (parser_->is_done()) return Dispatch();
    if (beast::iequals(head[bhttp::field::expect], "100-continue")) {
      auto go_on =
          std::make_shared<bhttp::response<bhttp::empty_body>>(bhttp::status::continue_, version_);
      Tcp().expires_after(state_.options.write_timeout);
      return bhttp::async_write(
          stream_, *go_on, [self = this->shared_from_this(), go_on](beast::error_code ec, size_t) {
            if (ec) return self->Finish();
            self->ReadBody();
          });
    }
    ReadBody();
  }

  void ReadBody() {
    Tcp().expires_after(state_.options.body_timeout);
    bhttp::async_read(stream_, buffer_, *parser_,
                      [self = this->shared_from_this()](beast::error_code ec, size_t) {
                        if (ec) return self->ReadFailed(ec, true);
                        self->request_->body = std::move(self->parser_->get().body());
                        self->Dispatch();
                      });
  }

  void ReadFailed(const beast::error_code& ec, bool in_body) {
    if (IsTimeout(ec)) {
      if (in_body) {
        Dropped(&Counters::body_timeout, "body_timeout");
      } else {
        Dropped(&Counters::header_timeout, "header_timeout");
      }
      return Finish();
    }
    if (IsGone(ec)) return Finish();
    if (ec == bhttp::error::header_limit) {
      state_.counters.header_too_large++;
      return Reply(ErrorResponse(431, absl::InvalidArgumentError(
                                          absl::StrCat("the request head is over ",
                                                       state_.options.max_header_bytes, " bytes"))),
                   true);
    }
    if (ec == bhttp::error::body_limit) {
      state_.counters.body_too_large++;
      return Reply(
          ErrorResponse(413, absl::InvalidArgumentError(absl::StrCat(
                                 "the request body is over ", state_.options.max_body_bytes,
                                 " bytes (counted after any chunked encoding)"))),
          true);
    }
    state_.counters.malformed++;
    Reply(ErrorResponse(400, absl::InvalidArgumentError(WhyNotHttp(ec))), true);
  }

  void Dispatch() {
    if (state_.router.IsInline(*request_)) return Reply(state_.router.Handle(*request_), false);
    const bool queued = state_.pool.TrySubmit([self = this->shared_from_this()] {
      auto res = std::make_shared<Response>(self->state_.router.Handle(*self->request_));
      // A large reply (a page of zones, a track) took tens of MB on the way (the service's
      // message, gRPC's copies, the JSON); glibc keeps what a thread freed in that thread's heap,
      // so eight workers would each hold their largest reply's worth: give it back now.
      if (res->body.size() >= kTrimAfterBytes) malloc_trim(0);
      net::post(self->state_.io, [self, res] { self->Reply(std::move(*res), false); });
    });
    if (!queued) {
      state_.counters.busy++;
      Response busy = ErrorResponse(
          503, absl::UnavailableError("every HTTP worker is busy and the queue is full; retry"));
      busy.set_header("Retry-After", "1");
      Reply(std::move(busy), false);
    }
  }

  // Writes `res`; then reads the next request, or closes when either side asked to.
  void Reply(Response res, bool close) {
    if (res.stream) return StartStream(std::move(res));
    if (closed_) return;
    bool keep = keep_alive_ && !close && !state_.stopping;
    for (const auto& [name, value] : res.headers) {
      if (beast::iequals(name, "Connection") && beast::iequals(value, "close")) keep = false;
    }
    const bool head_only = request_ != nullptr && request_->method == "HEAD";
    if (res.shared_body) {
      auto message = std::make_shared<bhttp::response<bhttp::span_body<const char>>>();
      message->body() = {res.shared_body->data(), res.shared_body->size()};
      Fill(*message, res, keep, head_only);
      return Send(message, res.shared_body, keep);
    }
    auto message = std::make_shared<bhttp::response<bhttp::string_body>>();
    message->body() = std::move(res.body);
    Fill(*message, res, keep, head_only);
    Send(message, nullptr, keep);
  }

  template <class Message>
  void Fill(Message& message, const Response& res, bool keep, bool head_only) {
    message.version(version_ == 10 ? 10 : 11);
    message.result(static_cast<unsigned>(res.status));
    for (const auto& [name, value] : res.headers) {
      if (!beast::iequals(name, "Connection")) message.insert(name, value);
    }
    if (!res.content_type.empty()) message.set(bhttp::field::content_type, res.content_type);
    message.keep_alive(keep);
    message.prepare_payload();
    if (head_only) {
      const auto length = message.payload_size();
      message.body() = {};
      if (length) message.content_length(*length);
    }
  }

  template <class Message>
  void Send(std::shared_ptr<Message> message, std::shared_ptr<const std::string> hold, bool keep) {
    Tcp().expires_after(state_.options.write_timeout);
    bhttp::async_write(
        stream_, *message,
        [self = this->shared_from_this(), message, hold, keep](beast::error_code ec, size_t) {
          if (ec) {
            if (IsTimeout(ec)) {
              self->Dropped(&Counters::write_timeout, "write_timeout");
            }
            return self->Finish();
          }
          if (keep) return self->WaitForRequest();
          self->Linger();
        });
  }

  // The head of a streamed reply, then its pieces from a thread of the body's own.
  void StartStream(Response res) {
    StreamedBody body = *std::move(res.stream);
    if (closed_ || state_.stopping) {
      body.done(false);
      return Finish();
    }
    chunked_ = version_ != 10;  // an HTTP/1.0 client reads to the end of the connection
    auto head = std::make_shared<bhttp::response<bhttp::empty_body>>();
    head->version(version_ == 10 ? 10 : 11);
    head->result(static_cast<unsigned>(res.status));
    for (const auto& [name, value] : res.headers) {
      if (!beast::iequals(name, "Connection")) head->insert(name, value);
    }
    if (!res.content_type.empty()) head->set(bhttp::field::content_type, res.content_type);
    head->keep_alive(false);
    head->chunked(chunked_);
    auto serializer = std::make_shared<bhttp::response_serializer<bhttp::empty_body>>(*head);
    Tcp().expires_after(state_.options.write_timeout);
    bhttp::async_write_header(stream_, *serializer,
                              [self = this->shared_from_this(), head, serializer,
                               body = std::move(body)](beast::error_code ec, size_t) mutable {
                                if (ec) {
                                  if (IsTimeout(ec))
                                    self->Dropped(&Counters::write_timeout, "write_timeout");
                                  body.done(false);
                                  return self->Finish();
                                }
                                self->RunStream(std::move(body));
                              });
  }

  void RunStream(StreamedBody body) {
    state_.FeedStarted();
    State* state = &state_;
    std::thread([self = this->shared_from_this(), body = std::move(body), state]() mutable {
      NameThisThread("uwb-http-feed");
      bool complete = false;
      for (;;) {
        std::string piece;
        const bool more = body.next(piece);
        if (!piece.empty() && !self->WriteFromFeed(std::move(piece), false)) break;
        if (!more) {
          complete = self->WriteFromFeed("", true);
          break;
        }
      }
      body.done(complete);
      net::post(state->io, [self] { self->Finish(); });
      self.reset();
      body = StreamedBody();
      state->FeedEnded();  // last: Stop may destroy the state once every feed ended
    }).detach();
  }

  // On a feed's thread: writes one piece (or the last, empty chunk) on the network thread and
  // waits for it. False when the client did not take it in write_timeout or went away.
  bool WriteFromFeed(std::string piece, bool last) {
    auto data = std::make_shared<std::string>(std::move(piece));
    auto written = std::make_shared<std::promise<bool>>();
    std::future<bool> done = written->get_future();
    net::post(state_.io, [self = this->shared_from_this(), data, written, last] {
      if (self->closed_) return written->set_value(false);
      auto finished = [self, data, written](beast::error_code ec, size_t) {
        if (IsTimeout(ec)) self->Dropped(&Counters::write_timeout, "write_timeout");
        written->set_value(!ec);
      };
      self->Tcp().expires_after(self->state_.options.write_timeout);
      if (!self->chunked_) {
        if (last) return written->set_value(true);
        return net::async_write(self->stream_, net::buffer(*data), finished);
      }
      if (last) return net::async_write(self->stream_, bhttp::make_chunk_last(), finished);
      net::async_write(self->stream_, bhttp::make_chunk(net::buffer(*data)), finished);
    });
    return done.get();
  }

  // After a reply that ends the connection: no more writes, and what the client still sends is
  // read and thrown away until it closes or kLingerTime passes.
  void Linger() {
    if (closed_) return;
    if constexpr (kTls) {
      return Finish();  // a TLS peer's unread bytes are dropped with its session
    } else {
      beast::error_code ignored;
      Tcp().socket().shutdown(tcp::socket::shutdown_send, ignored);
      Tcp().expires_after(kLingerTime);
      discard_.consume(discard_.size());
      stream_.async_read_some(discard_.prepare(16384),
                              [self = this->shared_from_this()](beast::error_code ec, size_t n) {
                                self->lingered_ += n;
                                if (ec || self->lingered_ > kLingerBytes) return self->Finish();
                                self->Linger();
                              });
    }
  }

  void Dropped(std::atomic<int64_t> Counters::*counter, const char* reason) {
    (state_.counters.*counter)++;
    state_.LogDrop(reason, peer_);
  }

  void Finish() {
    if (closed_) return;
    closed_ = true;
    beast::error_code ignored;
    Tcp().socket().shutdown(tcp::socket::shutdown_both, ignored);
    Tcp().close();
    state_.Forget(id_, address_);
  }

  State& state_;
  Stream stream_;
  const std::string address_, peer_;
  const int port_;
  const uint64_t id_;
  beast::flat_buffer buffer_, discard_;
  std::optional<bhttp::request_parser<bhttp::string_body>> parser_;
  std::shared_ptr<Request> request_;
  std::optional<std::chrono::steady_clock::time_point> waiting_since_;
  unsigned version_ = 11;
  bool keep_alive_ = false, chunked_ = true, closed_ = false;
  int64_t requests_ = 0;
  size_t lingered_ = 0;
};

// A connection over a limit gets a short 503 (plaintext only) and is closed at once.
void RefuseConnection(tcp::socket& socket, bool tls, const char* why) {
  beast::error_code ignored;
  if (!tls) {
    const std::string body =
        absl::StrCat("{\"code\":\"UNAVAILABLE\",\"message\":\"", why, "; retry later\"}");
    const std::string reply = absl::StrCat(
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nRetry-After: "
        "1\r\nConnection: close\r\nContent-Length: ",
        body.size(), "\r\n\r\n", body);
    socket.non_blocking(true, ignored);
    socket.write_some(net::buffer(reply), ignored);
    socket.shutdown(tcp::socket::shutdown_send, ignored);
  }
  socket.close(ignored);
}

}  // namespace

void State::Accept() {
  acceptor.async_accept(io, [this](beast::error_code ec, tcp::socket socket) {
    if (stopping || ec == net::error::operation_aborted) return;
    if (ec) {
      // Out of descriptors, say: try again shortly rather than spin or give up.
      if (auto left_out = drops.Admit("accept")) {
        Log(LogLevel::kWarning, "http.accept_failed",
            {{"error", ec.message()}, {"lines_left_out", *left_out}});
      }
      accept_retry.expires_after(std::chrono::milliseconds(50));
      accept_retry.async_wait([this](beast::error_code e) {
        if (!e && !stopping) Accept();
      });
      return;
    }
    OnAccepted(std::move(socket));
    Accept();
  });
}

void State::OnAccepted(tcp::socket socket) {
  beast::error_code ec;
  const tcp::endpoint peer = socket.remote_endpoint(ec);
  if (ec) return;  // it went away already
  std::string address = peer.address().to_string();
  if (peer.address().is_v6() && peer.address().to_v6().is_v4_mapped()) {
    address = net::ip::make_address_v4(net::ip::v4_mapped, peer.address().to_v6()).to_string();
  }
  const bool tls_on = tls.has_value();
  int& mine = per_client[address];
  if (mine >= options.max_connections_per_client) {
    counters.refused_client_limit++;
    LogDrop("client_limit", address);
    return RefuseConnection(socket, tls_on, "this client address has its most connections open");
  }
  if (counters.open.load() >= options.max_connections && !EvictLongestWaiting()) {
    counters.refused_connection_limit++;
    LogDrop("connection_limit", address);
    return RefuseConnection(socket, tls_on, "the HTTP listener has its most connections open");
  }
  ++mine;
  counters.open++;
  counters.total++;
  socket.set_option(tcp::no_delay(true), ec);  // feed events are small: no Nagle wait
  const uint64_t id = next_id++;
  const int port = peer.port();
  std::shared_ptr<SessionBase> session;
  if (tls_on) {
    auto s = std::make_shared<Session<beast::ssl_stream<beast::tcp_stream>>>(
        *this, beast::ssl_stream<beast::tcp_stream>(beast::tcp_stream(std::move(socket)), *tls),
        address, port, id);
    session = s;
    sessions[id] = session;
    s->Start();
  } else {
    auto s = std::make_shared<Session<beast::tcp_stream>>(
        *this, beast::tcp_stream(std::move(socket)), address, port, id);
    session = s;
    sessions[id] = session;
    s->Start();
  }
}

bool State::EvictLongestWaiting() {
  std::shared_ptr<SessionBase> longest;
  std::chrono::steady_clock::time_point since = std::chrono::steady_clock::time_point::max();
  for (const auto& [id, weak] : sessions) {
    std::shared_ptr<SessionBase> session = weak.lock();
    if (!session) continue;
    if (const auto waiting = session->waiting_since(); waiting && *waiting < since) {
      since = *waiting;
      longest = std::move(session);
    }
  }
  if (!longest) return false;
  counters.overload++;
  LogDrop("overload", "(the longest waiting connection)");
  longest->Close();
  return true;
}

void State::Forget(uint64_t id, const std::string& address) {
  sessions.erase(id);
  if (auto it = per_client.find(address); it != per_client.end() && --it->second <= 0) {
    per_client.erase(it);
  }
  counters.open--;
}

void State::LogDrop(const char* reason, const std::string& peer) {
  if (auto left_out = drops.Admit(reason)) {
    Log(LogLevel::kWarning, "http.client_dropped",
        {{"reason", reason}, {"peer", peer}, {"lines_left_out", *left_out}});
  }
}

void State::FeedStarted() {
  std::lock_guard<std::mutex> lock(feeds_mutex);
  ++feeds_running;
}

void State::FeedEnded() {
  std::lock_guard<std::mutex> lock(feeds_mutex);
  --feeds_running;
  feeds_ended.notify_all();
}

absl::StatusOr<std::unique_ptr<Listener>> Listener::Start(const std::string& host, int port,
                                                          const ListenerTls& tls,
                                                          const Router& router,
                                                          const ListenerOptions& options) {
  auto state = std::make_shared<State>(router, options);
  if (!tls.cert_path.empty()) {
    net::ssl::context context(net::ssl::context::tls_server);
    beast::error_code ec;
    context.set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 |
                            net::ssl::context::no_sslv3 | net::ssl::context::no_tlsv1 |
                            net::ssl::context::no_tlsv1_1,
                        ec);
    if (!ec) context.use_certificate_chain_file(tls.cert_path, ec);
    if (!ec) context.use_private_key_file(tls.key_path, net::ssl::context::pem, ec);
    if (ec) {
      return absl::InvalidArgumentError(absl::StrCat("--tls-cert '", tls.cert_path,
                                                     "' / --tls-key '", tls.key_path,
                                                     "': OpenSSL refused them for the HTTP "
                                                     "listener: ",
                                                     ec.message()));
    }
    state->tls.emplace(std::move(context));
  }
  beast::error_code ec;
  tcp::resolver resolver(state->io);
  const auto endpoints = resolver.resolve(host, std::to_string(port), tcp::resolver::passive, ec);
  if (ec || endpoints.empty()) {
    return absl::UnavailableError(absl::StrCat("cannot resolve '", host, "': ", ec.message()));
  }
  const tcp::endpoint endpoint = endpoints.begin()->endpoint();
  state->acceptor.open(endpoint.protocol(), ec);
  // SO_REUSEADDR only: with SO_REUSEPORT a second server would bind the same port and the
  // kernel would split connections between the two. Accepted sockets inherit SO_SNDBUF.
  if (!ec) state->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec && options.socket_send_buffer_bytes > 0) {
    state->acceptor.set_option(net::socket_base::send_buffer_size(options.socket_send_buffer_bytes),
                               ec);
  }
  if (!ec) state->acceptor.bind(endpoint, ec);
  if (!ec) state->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return absl::UnavailableError(ec.message());
  state->port = state->acceptor.local_endpoint().port();
  state->Accept();
  state->network = std::thread([raw = state.get()] {
    NameThisThread("uwb-http-net");
    raw->io.run();
  });
  return std::unique_ptr<Listener>(new Listener(std::move(state)));
}

Listener::~Listener() { Stop(); }

int Listener::port() const { return state_->port; }

ListenerStats Listener::stats() const {
  const Counters& c = state_->counters;
  ListenerStats s;
  s.connections_open = c.open.load();
  s.connections_total = c.total.load();
  s.refused_connection_limit = c.refused_connection_limit.load();
  s.refused_client_limit = c.refused_client_limit.load();
  s.dropped_header_timeout = c.header_timeout.load();
  s.dropped_body_timeout = c.body_timeout.load();
  s.dropped_write_timeout = c.write_timeout.load();
  s.dropped_overload = c.overload.load();
  s.rejected_header_too_large = c.header_too_large.load();
  s.rejected_body_too_large = c.body_too_large.load();
  s.rejected_malformed = c.malformed.load();
  s.rejected_busy = c.busy.load();
  return s;
}

void Listener::Stop() {
  State& s = *state_;
  if (s.stopped) return;
  s.stopped = true;
  // 1. No new connections, and every open one closed (pending reads and writes end).
  std::promise<void> closed;
  net::post(s.io, [&s, &closed] {
    s.stopping = true;
    beast::error_code ignored;
    s.acceptor.close(ignored);
    s.accept_retry.cancel();
    std::vector<std::shared_ptr<SessionBase>> open;
    for (const auto& [id, weak] : s.sessions) {
      if (auto session = weak.lock()) open.push_back(std::move(session));
    }
    for (const auto& session : open) session->Close();
    closed.set_value();
  });
  closed.get_future().wait();
  // 2. Running handlers finish (their replies find their connections closed).
  s.pool.Stop();
  // 3. Streamed bodies end: their writes fail on closed connections.
  {
    std::unique_lock<std::mutex> lock(s.feeds_mutex);
    s.feeds_ended.wait(lock, [&s] { return s.feeds_running == 0; });
  }
  // 4. The network thread runs out of work.
  s.work.reset();
  s.io.stop();
  if (s.network.joinable()) s.network.join();
}

}  // namespace uwb::http
