#include "server/http/http_server.h"

#include <algorithm>
#include <chrono>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/client_context.h"
#include "server/core/status_macros.h"
#include "server/edge/accept_guard.h"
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
std::set<std::string> ListParam(const Request& req, const char* name) {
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
  if (!tls && !address.IsLoopback()) {
    Log(LogLevel::kWarning, "http.insecure_remote",
        {{"listen", options.listen},
         {"why",
          "plaintext on a non-loopback address (--allow-insecure-remote): bearer tokens "
          "cross the network unencrypted"}});
  }
  h->feed_ = std::make_unique<FeedHub>(*h->sources_.tracker, h->sources_.zones, options.feed);
  h->Routes();
  // A quarter of the process's descriptors at most: the rest are gRPC's share and the
  // database's (accept_guard.h), so that no flood of either kind takes the other's.
  ListenerOptions limits = options.limits;
  if (const int64_t files = edge::OpenFilesLimit(); files > 0) {
    limits.max_connections = static_cast<int>(
        std::min<int64_t>(limits.max_connections, std::max<int64_t>(16, files / 4)));
  }
  absl::StatusOr<std::unique_ptr<Listener>> listener =
      Listener::Start(address.host, address.port, {security.tls_cert_path, security.tls_key_path},
                      h->router_, limits);
  if (!listener.ok()) {
    h->feed_->Stop();
    if (listener.status().code() != absl::StatusCode::kUnavailable) return listener.status();
    std::string why = edge::WhyCannotBind(address);
    if (why.empty()) why = std::string(listener.status().message());
    return absl::UnavailableError(
        absl::StrCat("cannot listen on --http-listen '", options.listen, "': ", why));
  }
  h->listener_ = *std::move(listener);
  h->port_ = h->listener_->port();
  Log(LogLevel::kInfo, "http.started",
      {{"listen", options.listen},
       {"port", h->port_},
       {"tls", tls ? "on" : "off"},
       {"max_feed_clients", options.feed.max_clients},
       {"max_connections", limits.max_connections},
       {"max_connections_per_client", limits.max_connections_per_client}});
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
  Router& r = router_;
  // Authentication before any work: an API request without a valid token (or with a header no
  // token has) is refused on its head, before its body is read or a service is called; the
  // route's service then checks the roles of its method.
  r.SetAdmit([this](const Request& req) -> std::optional<Response> {
    if (req.path.rfind("/api/v1/", 0) != 0) return std::nullopt;
    std::string header;
    absl::StatusOr<edge::Principal> who =
        sources_.auth->AuthorizeHeader(AuthorizationOf(req, header), PeerOf(req),
                                       absl::StrCat(req.method, " ", req.path), edge::kAnyRole);
    if (who.ok()) return std::nullopt;
    Response res;
    ReplyError(res, who.status());
    return res;
  });
  RegisterApiRoutes(r, sources_.channel);
  RegisterStaticRoutes(r, options_.site, *sources_.auth);  // the live map page

  // Liveness: the process answers HTTP (on the network thread: it answers while every worker
  // is busy). Readiness: it also takes writes (gRPC health).
  r.Get(
      "/healthz",
      [](const Request&, Response& res) { ReplyJson(res, 200, "{\"status\":\"SERVING\"}"); }, true);
  r.Get("/readyz", [this](const Request&, Response& res) {
    const bool ready = Ready();
    ReplyJson(res, ready ? 200 : 503,
              absl::StrCat("{\"status\":\"", ready ? "SERVING" : "NOT_SERVING", "\"}"));
  });

  r.Get("/metrics", [this](const Request& req, Response& res) {
    std::string header;
    if (auto who = sources_.auth->AuthorizeHeader(AuthorizationOf(req, header), PeerOf(req),
                                                  "GET /metrics", edge::kReaders);
        !who.ok()) {
      return ReplyError(res, who.status());
    }
    const ListenerStats edge_stats = listener_ ? listener_->stats() : ListenerStats();
    const MetricsSources m{sources_.store, sources_.tracker, sources_.ingest,     sources_.limits,
                           feed_.get(),    sources_.zones,   sources_.mqtt_stats, &edge_stats};
    res.set_content(RenderMetrics(m, Ready()), "text/plain; version=0.0.4; charset=utf-8");
  });

  // The push feed (Server-Sent Events), roles of its gRPC twin Positioning/WatchPositions.
  r.Get("/api/v1/feed", [this](const Request& req, Response& res) {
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
    res.content_type = "text/event-stream";
    const std::chrono::milliseconds heartbeat = options_.feed.heartbeat;
    const size_t max_batch = std::max<size_t>(options_.feed.max_batch, 1);
    auto first = std::make_shared<bool>(true);
    res.stream =
        StreamedBody{[sub = *sub, first, heartbeat, max_batch](std::string& out) {
                       if (*first) {
                         *first = false;
                         out = Event("subscribed", Envelope("subscribed", *sub) + "}");
                         return true;
                       }
                       FeedHub::Subscription::Batch batch = sub->Wait(heartbeat);
                       if (batch.skipped > 0) {
                         out += Event("skipped", absl::StrCat(Envelope("skipped", *sub),
                                                              ",\"skipped\":", batch.skipped, "}"));
                       }
                       AppendSseMessages(Envelope("message", *sub), batch.items, max_batch, out);
                       if (out.empty() && !batch.stopped) out = ": keepalive\n\n";
                       return !batch.stopped;
                     },
                     [hub = feed_.get(), sub = *sub](bool) { hub->Unsubscribe(*sub); }};
  });
}

void HttpServer::Stop() {
  if (stopped_) return;
  stopped_ = true;
  feed_->Stop();  // open feeds end now and free their threads
  if (listener_) listener_->Stop();
  const FeedStats f = feed_->stats();
  Log(LogLevel::kInfo, "http.stopped",
      {{"feed_subscriptions", f.subscriptions_total},
       {"feed_items_sent", f.items_sent},
       {"feed_items_skipped", f.items_skipped}});
}

HttpServer::~HttpServer() { Stop(); }

}  // namespace uwb::http
