// The HTTP listener of uwb-server (--http-listen): the REST resources (api_routes.h), the live
// push feed as Server-Sent Events (feed.h), /metrics, and the /healthz and /readyz probes, on
// an event-driven listener (listener.h: bounded connections, time and bytes) with TLS from the
// same files as gRPC. Off unless an address is given; loopback unless TLS or
// allow_insecure_remote, like --listen. Start and Stop from one thread.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/channel.h"
#include "server/edge/auth.h"
#include "server/edge/ingest_counters.h"
#include "server/edge/stream_limits.h"
#include "server/http/feed.h"
#include "server/http/listener.h"
#include "server/http/router.h"
#include "server/http/site.h"
#include "storage/store.h"
#include "uwb/v1/mqtt.pb.h"

namespace uwb::http {

struct HttpOptions {
  std::string listen;  // host:port or [ipv6]:port; empty: no HTTP listener
  FeedOptions feed;
  // Connections, deadlines, sizes and workers. Tests whose feed readers start late make
  // write_timeout long; a small socket_send_buffer_bytes keeps a stalled feed client from
  // pinning megabytes in the kernel before its queue starts skipping.
  ListenerOptions limits;
  SiteOptions site;  // the live map's floor plan (--http-floor-plan*)
};

// What the listener serves from; owned by the UwbServer, alive until Stop returns.
struct HttpSources {
  std::shared_ptr<grpc::Channel> channel;  // in-process channel to the gRPC services
  const edge::Authorizer* auth = nullptr;
  live::PositionTracker* tracker = nullptr;
  storage::Store* store = nullptr;
  const edge::IngestCounters* ingest = nullptr;
  const edge::StreamLimits* limits = nullptr;
  zones::ZoneMonitor* zones = nullptr;                 // fence_events and the feed's zone filter
  std::function<v1::MqttPublisherStats()> mqtt_stats;  // /metrics; empty when MQTT is off
};

// TLS and remote access settings shared with gRPC's --listen.
struct HttpSecurity {
  std::string tls_cert_path, tls_key_path;
  bool allow_insecure_remote = false;
};

// The checks Start makes before binding (address, TLS pair, loopback), errors naming the flag.
absl::Status CheckHttpOptions(const HttpOptions& options, const HttpSecurity& security);

class HttpServer {
 public:
  static absl::StatusOr<std::unique_ptr<HttpServer>> Start(const HttpOptions& options,
                                                           const HttpSecurity& security,
                                                           HttpSources sources);
  ~HttpServer();

  int port() const { return port_; }
  // Ends every feed, stops listening and waits for running requests. Idempotent.
  void Stop();

 private:
  HttpServer() = default;
  void Routes();
  bool Ready();

  HttpOptions options_;
  HttpSources sources_;
  std::unique_ptr<FeedHub> feed_;
  Router router_;
  std::unique_ptr<Listener> listener_;
  int port_ = 0;
  bool stopped_ = false;
};

}  // namespace uwb::http
