#include "server/http/http_server.h"

#include <sys/socket.h>

#include <algorithm>
#include <chrono>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/client_context.h"
#include "httplib.h"
#include "server/core/status_macros.h"
#include "server/edge/listen_address.h"
#include "server/edge/tls_files.h"
#include "server/http/api_routes.h"
#include "server/http/json.h"
#include "server/http/metrics.h"
#include "server/http/reply.h"
#include "server/http/static_routes.h"
#include "server/util/log.h"
#include "server/util/thread_name.h"

namespace uwb::http {
namespace {

using edge::kReaders;

// edge::ParseListenAddress names --listen; this listener's flag is --http-listen.
absl::StatusOr<edge::ListenAddress> ParseHttpListen(const std::string& text) {
  absl::StatusOr<edge::ListenAddress> a = edge::ParseListenAddress(text);
  if (a.ok()) return a;
  std::string message(a.status().message());
  if (absl::StartsWith(message, "--listen ")) message = "--http-" + message.substr(2);
  return absl::InvalidArgumentError(message);
}

// One Server-Sent Event: `event: <name>` and its JSON data on one line.
std::string Event(const char* name, const std::string& data) {
  return absl::StrCat("event: ", name, "\ndata: ", data, "\n\n");
}

std::string Envelope(const char* event, const FeedHub::Subscription& s) {
  return absl::StrCat("{\"event\":\"", event, "\",\"topic\":", JsonString(s.topic()),
                      ",\"subscription_id\":", s.id());
}

// The values of a repeatable, comma-separated query parameter ("tag_id=T1,T2&tag_id=T3").
std::set<std::string> ListParam(const httplib::Request& req, const char* name) {
  std::set<std::string> values;
  for (size_t k = 0; k < req.get_param_value_count(name); ++k) {
    for (absl::string_view v :
         absl::StrSplit(req.get_param_value(name, k), ',', absl::SkipEmpty())) {
      values.insert(std::string(v));
    }
  }
  return values;
}

// A feed filtered by a zone that does not exist would wait forever in silence: refuse it.
absl::Status CheckZonesExist(storage::Store& store, const std::set<std::string>& wanted) {
  if (wanted.empty()) return absl::OkStatus();
  absl::StatusOr<std::vector<zones::ZoneRecord>> zones = store.zones().ListZones();
  if (!zones.ok()) return zones.status();
  for (const std::string& id : wanted) {
    if (std::none_of(zones->begin(), zones->end(),
                     [&](const zones::ZoneRecord& z) { return z.zone.id == id; })) {
      return absl::NotFoundError(absl::StrCat("query parameter zone_id='", id,
                                              "' names no zone; GET /api/v1/zones lists them"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckHttpOptions(const HttpOptions& options, const HttpSecurity& security) {
  if (options.listen.empty()) return absl::OkStatus();
  absl::StatusOr<edge::ListenAddress> address = ParseHttpListen(options.listen);
  if (!address.ok()) return address.status();
  const bool tls = !security.tls_cert_path.empty() || !security.tls_key_path.empty();
  if (tls) {
    if (security.tls_cert_path.empty() || security.tls_key_path.empty()) {
      return absl::InvalidArgumentError("TLS needs both --tls-cert and --tls-key");
    }
    if (absl::StatusOr<edge::TlsPair> pair =
            edge::LoadTlsPair(security.tls_cert_path, security.tls_key_path);
        !pair.ok()) {
      return pair.status();
    }
  } else if (!address->IsLoopback() && !security.allow_insecure_remote) {
    return absl::FailedPreconditionError(absl::StrCat(
        "--http-listen '", options.listen,
        "' is not a loopback address (127.0.0.0/8, ::1, localhost) and TLS is off: bearer "
        "tokens would cross the network in the clear; give --tls-cert and --tls-key, or "
        "--allow-insecure-remote on a trusted network"));
  }
  if (options.feed.max_clients < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--http-max-feed-clients ", options.feed.max_clients, " is not accepted; use 1 or more"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<HttpServer>> HttpServer::Start(const HttpOptions& options,
                                                              const HttpSecurity& security,
                                                              HttpSources sources) {
  UWB_RETURN_IF_ERROR(CheckHttpOptions(options, security));
  const edge::ListenAddress address = *ParseHttpListen(options.listen);
  std::unique_ptr<HttpServer> h(new HttpServer());
  h->options_ = options;
  h->sources_ = std::move(sources);
  const bool tls = !security.tls_cert_path.empty();
  if (tls) {
    auto ssl = std::make_unique<httplib::SSLServer>(security.tls_cert_path.c_str(),
                                                    security.tls_key_path.c_str());
    if (!ssl->is_valid()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--tls-cert '", security.tls_cert_path, "' / --tls-key '",
                       security.tls_key_path, "': OpenSSL refused them for the HTTP listener"));
    }
    h->server_ = std::move(ssl);
  } else {
    h->server_ = std::make_unique<httplib::Server>();
  }
  if (!tls && !address.IsLoopback()) {
    Log(LogLevel::kWarning, "http.insecure_remote",
        {{"listen", options.listen},
         {"why",
          "plaintext on a non-loopback address (--allow-insecure-remote): bearer tokens "
          "cross the network unencrypted"}});
  }
  h->feed_ = std::make_unique<FeedHub>(*h->sources_.tracker, h->sources_.zones, options.feed);
  // Each open feed holds a worker for its lifetime; the rest serve everything else.
  const size_t workers = static_cast<size_t>(options.feed.max_clients + options.api_threads);
  h->server_->new_task_queue = [workers] { return new httplib::ThreadPool(workers); };
  // SO_REUSEADDR only: with SO_REUSEPORT (httplib's default on Linux) a second server would bind
  // the same port and the kernel would split connections between the two.
  // Accepted connections inherit the listening socket's SO_SNDBUF.
  h->server_->set_socket_options([send_buffer = options.socket_send_buffer_bytes](socket_t sock) {
    const int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    if (send_buffer > 0) {
      setsockopt(sock, SOL_SOCKET, SO_SNDBUF, &send_buffer, sizeof send_buffer);
    }
  });
  h->server_->set_tcp_nodelay(true);  // feed events are small and must not wait for Nagle
  h->server_->set_keep_alive_timeout(options.keep_alive_s);
  h->server_->set_write_timeout(options.write_timeout_s, 0);
  h->server_->set_payload_max_length(1 << 20);
  h->Routes();
  h->port_ = address.port == 0
                 ? h->server_->bind_to_any_port(address.host)
                 : (h->server_->bind_to_port(address.host, address.port) ? address.port : -1);
  if (h->port_ <= 0) {
    std::string why = edge::WhyCannotBind(address);
    if (why.empty()) why = "the HTTP listener could not bind it";
    h->feed_->Stop();
    return absl::UnavailableError(
        absl::StrCat("cannot listen on --http-listen '", options.listen, "': ", why));
  }
  h->listener_ = std::thread([raw = h->server_.get()] { raw->listen_after_bind(); });
  Log(LogLevel::kInfo, "http.started",
      {{"listen", options.listen},
       {"port", h->port_},
       {"tls", tls ? "on" : "off"},
       {"max_feed_clients", options.feed.max_clients}});
  return h;
}

bool HttpServer::Ready() {
  // The gRPC health service's answer, so /readyz and grpc.health.v1 always agree.
  auto health = grpc::health::v1::Health::NewStub(sources_.channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  return health->Check(&context, request, &response).ok() &&
         response.status() == grpc::health::v1::HealthCheckResponse::SERVING;
}

void HttpServer::Routes() {
  httplib::Server& s = *server_;
  // Authentication before any work: an API request without a valid token (or with a header no
  // token has) is refused here, before its body is read or a service is called; the route's
  // service then checks the roles of its method.
  s.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    if (req.path.rfind("/api/v1/", 0) != 0) return httplib::Server::HandlerResponse::Unhandled;
    std::string header;
    absl::StatusOr<edge::Principal> who =
        sources_.auth->AuthorizeHeader(AuthorizationOf(req, header), PeerOf(req),
                                       absl::StrCat(req.method, " ", req.path), edge::kAnyRole);
    if (who.ok()) return httplib::Server::HandlerResponse::Unhandled;
    res.set_header("Connection", "close");  // a body that may follow is not read
    ReplyError(res, who.status());
    return httplib::Server::HandlerResponse::Handled;
  });
  RegisterApiRoutes(s, sources_.channel);
  RegisterStaticRoutes(s, options_.site, *sources_.auth);  // the live map page

  // Liveness: the process answers HTTP. Readiness: it also takes writes (gRPC health).
  s.Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
    ReplyJson(res, 200, "{\"status\":\"SERVING\"}");
  });
  s.Get("/readyz", [this](const httplib::Request&, httplib::Response& res) {
    const bool ready = Ready();
    ReplyJson(res, ready ? 200 : 503,
              absl::StrCat("{\"status\":\"", ready ? "SERVING" : "NOT_SERVING", "\"}"));
  });

  s.Get("/metrics", [this](const httplib::Request& req, httplib::Response& res) {
    std::string header;
    if (auto who = sources_.auth->AuthorizeHeader(AuthorizationOf(req, header), PeerOf(req),
                                                  "GET /metrics", edge::kReaders);
        !who.ok()) {
      return ReplyError(res, who.status());
    }
    const MetricsSources m{sources_.store, sources_.tracker, sources_.ingest,    sources_.limits,
                           feed_.get(),    sources_.zones,   sources_.mqtt_stats};
    res.set_content(RenderMetrics(m, Ready()), "text/plain; version=0.0.4; charset=utf-8");
  });

  // The push feed (Server-Sent Events), roles of its gRPC twin Positioning/WatchPositions.
  s.Get("/api/v1/feed", [this](const httplib::Request& req, httplib::Response& res) {
    std::string header;
    if (auto who = sources_.auth->AuthorizeHeader(AuthorizationOf(req, header), PeerOf(req),
                                                  "GET /api/v1/feed", edge::kReaders);
        !who.ok()) {
      return ReplyError(res, who.status());
    }
    if (absl::Status s = CheckParams(req, {"topic", "tag_id", "zone_id"}, {"tag_id", "zone_id"});
        !s.ok()) {
      return ReplyError(res, s);
    }
    const std::string topic =
        req.has_param("topic") ? req.get_param_value("topic") : kLocationUpdates;
    FeedFilter filter{ListParam(req, "tag_id"), ListParam(req, "zone_id")};
    if (absl::Status s = CheckZonesExist(*sources_.store, filter.zones); !s.ok())
      return ReplyError(res, s);
    absl::StatusOr<std::shared_ptr<FeedHub::Subscription>> sub =
        feed_->Subscribe(topic, std::move(filter));
    if (!sub.ok()) return ReplyError(res, sub.status());
    Log(LogLevel::kDebug, "http.feed_opened",
        {{"peer", PeerOf(req)}, {"subscription", (*sub)->id()}, {"topic", topic}});
    res.set_header("Cache-Control", "no-store");
    res.set_header("Connection", "close");  // a feed's connection ends with it
    const std::chrono::milliseconds heartbeat = options_.feed.heartbeat;
    const size_t max_batch = std::max<size_t>(options_.feed.max_batch, 1);
    auto first = std::make_shared<bool>(true);
    res.set_chunked_content_provider(
        "text/event-stream",
        [sub = *sub, first, heartbeat, max_batch](size_t, httplib::DataSink& sink) {
          std::string out;
          if (*first) {
            *first = false;
            NameThisThread("uwb-http-feed");  // a pool worker, this feed's for its lifetime
            out = Event("subscribed", Envelope("subscribed", *sub) + "}");
            return sink.write(out.data(), out.size());
          }
          FeedHub::Subscription::Batch batch = sub->Wait(heartbeat);
          if (batch.skipped > 0) {
            out += Event("skipped", absl::StrCat(Envelope("skipped", *sub),
                                                 ",\"skipped\":", batch.skipped, "}"));
          }
          AppendSseMessages(Envelope("message", *sub), batch.items, max_batch, out);
          if (out.empty() && !batch.stopped) out = ": keepalive\n\n";
          if (!out.empty() && !sink.write(out.data(), out.size())) return false;
          if (batch.stopped) sink.done();
          return true;
        },
        [hub = feed_.get(), sub = *sub](bool) { hub->Unsubscribe(*sub); });
  });

  s.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // a route's own error reply
    if (res.status == 404) {
      ReplyError(res, absl::NotFoundError(absl::StrCat("no resource ", req.method, " ", req.path,
                                                       "; the routes are listed in the README "
                                                       "(HTTP API)")));
    } else {
      ReplyJson(res, res.status,
                ErrorJson(absl::UnknownError(absl::StrCat("HTTP status ", res.status))));
    }
  });
  s.set_exception_handler(
      [](const httplib::Request& req, httplib::Response& res, std::exception_ptr e) {
        std::string what = "unknown exception";
        try {
          std::rethrow_exception(e);
        } catch (const std::exception& x) {
          what = x.what();
        } catch (...) {
        }
        Log(LogLevel::kError, "http.handler_failed",
            {{"method", req.method}, {"path", req.path}, {"error", what}});
        ReplyError(res, absl::InternalError(absl::StrCat("the request failed: ", what)));
      });
}

void HttpServer::Stop() {
  if (stopped_) return;
  stopped_ = true;
  feed_->Stop();  // open feeds end now and free their workers
  server_->stop();
  if (listener_.joinable()) listener_.join();  // after the pool's workers finished
  const FeedStats f = feed_->stats();
  Log(LogLevel::kInfo, "http.stopped",
      {{"feed_subscriptions", f.subscriptions_total},
       {"feed_items_sent", f.items_sent},
       {"feed_items_skipped", f.items_skipped}});
}

HttpServer::~HttpServer() { Stop(); }

}  // namespace uwb::http
