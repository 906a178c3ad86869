#include "server/uwb_server.h"

#include <malloc.h>

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "grpc/grpc.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "grpcpp/security/server_credentials.h"
#include "grpcpp/server_builder.h"
#include "server/core/status_macros.h"
#include "server/edge/accept_guard.h"
#include "server/edge/call_method.h"
#include "server/edge/listen_address.h"
#include "server/edge/tls_files.h"
#include "server/rpc/malformed_request.h"
#include "server/util/log.h"
#include "server/wire/zone_convert.h"

namespace uwb {
namespace {

// What /metrics reads of the MQTT publisher (none when MQTT is off); it outlives the HTTP server.
std::function<v1::MqttPublisherStats()> MqttStatsOf(const mqtt::MqttPublisher* publisher) {
  if (publisher == nullptr) return nullptr;
  return [publisher] { return publisher->stats(); };
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials(const ServerConfig& c) {
  if (c.tls_cert_path.empty() && c.tls_key_path.empty()) {
    return grpc::InsecureServerCredentials();
  }
  if (c.tls_cert_path.empty() || c.tls_key_path.empty()) {
    return absl::InvalidArgumentError("TLS needs both --tls-cert and --tls-key");
  }
  UWB_ASSIGN_OR_RETURN(edge::TlsPair pair, edge::LoadTlsPair(c.tls_cert_path, c.tls_key_path));
  grpc::SslServerCredentialsOptions options;
  options.pem_key_cert_pairs.push_back({pair.key_pem, pair.cert_pem});
  return grpc::SslServerCredentials(options);
}

// Counts the calls running on the server: an interceptor lives exactly as long as its call.
class CallCounter final : public grpc::experimental::Interceptor {
 public:
  explicit CallCounter(std::shared_ptr<std::atomic<int>> running) : running_(std::move(running)) {
    ++*running_;
  }
  ~CallCounter() override { --*running_; }
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    methods->Proceed();
  }

 private:
  std::shared_ptr<std::atomic<int>> running_;
};

class CallCounterFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit CallCounterFactory(std::shared_ptr<std::atomic<int>> running)
      : running_(std::move(running)) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo*) override {
    return new CallCounter(running_);
  }

 private:
  std::shared_ptr<std::atomic<int>> running_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<UwbServer>> UwbServer::Start(ServerConfig config) {
  edge::AcceptGuard::Install();
  absl::StatusOr<edge::ListenAddress> address = edge::ParseListenAddress(config.listen);
  if (!address.ok()) return address.status();
  UWB_ASSIGN_OR_RETURN(std::shared_ptr<grpc::ServerCredentials> credentials, Credentials(config));
  const http::HttpSecurity http_security{config.tls_cert_path, config.tls_key_path,
                                         config.allow_insecure_remote};
  UWB_RETURN_IF_ERROR(http::CheckHttpOptions(config.http, http_security));
  const bool tls = !config.tls_cert_path.empty();
  if (!tls && !address->IsLoopback()) {
    if (!config.allow_insecure_remote) {
      return absl::FailedPreconditionError(absl::StrCat(
          "--listen '", config.listen,
          "' is not a loopback address (127.0.0.0/8, ::1, localhost) and TLS is off: tokens and "
          "samples would cross the network in the clear; give --tls-cert and --tls-key, or "
          "--allow-insecure-remote on a trusted network"));
    }
    Log(LogLevel::kWarning, "server.insecure_remote",
        {{"listen", config.listen},
         {"why",
          "plaintext on a non-loopback address (--allow-insecure-remote): tokens and "
          "samples cross the network unencrypted"}});
  }
  std::unique_ptr<UwbServer> s(new UwbServer());
  s->config_ = std::move(config);
  absl::StatusOr<std::unique_ptr<storage::Store>> store = storage::Store::Open(s->config_.store);
  if (!store.ok()) return store.status();
  s->store_ = std::move(*store);
  if (!s->store_->migration_backup_path().empty()) {
    Log(LogLevel::kInfo, "store.migrated",
        {{"db", s->config_.store.path}, {"backup", s->store_->migration_backup_path()}});
  }
  s->tracker_ = std::make_unique<live::PositionTracker>(*s->store_, s->config_.positioning);
  if (s->config_.mqtt) {
    UWB_ASSIGN_OR_RETURN(std::unique_ptr<mqtt::MqttPublisher> publisher,
                         mqtt::MqttPublisher::Start(*s->config_.mqtt, *s->tracker_, *s->store_));
    s->mqtt_ = std::move(publisher);
  }
  UWB_ASSIGN_OR_RETURN(std::unique_ptr<zones::ZoneMonitor> zone_monitor,
                       zones::ZoneMonitor::Start(*s->store_, *s->tracker_, s->config_.zones));
  s->zones_ = std::move(zone_monitor);
  if (s->mqtt_) {
    // Zone events go out on <prefix>/<site>/zones/<zone>/events; zone ids are checked as topic
    // levels when zones are created, so a refusal here is a defect worth a log line.
    s->zones_->AddListener([publisher = s->mqtt_.get()](const zones::ZoneEvent& event) {
      v1::ZoneEvent proto;
      wire::ZoneEventToProto(event, &proto);
      if (absl::Status st = publisher->PublishZoneEvent(event.zone, proto); !st.ok()) {
        Log(LogLevel::kError, "mqtt.zone_event_refused",
            {{"zone", event.zone}, {"error", std::string(st.message())}});
      }
    });
  }
  s->limits_ = std::make_unique<edge::StreamLimits>(s->config_.stream_limits);
  s->ingest_ = std::make_unique<rpc::IngestService>(*s->store_, s->config_.auth, *s->limits_,
                                                    s->config_.ingest, s->tracker_.get());
  s->fleet_ = std::make_unique<rpc::FleetService>(*s->store_, s->config_.auth, s->tracker_.get(),
                                                  s->zones_.get(), s->limits_.get());
  s->jobs_ = std::make_unique<jobs::CalibrationJobs>(*s->store_, s->config_.jobs);
  s->calibration_ = std::make_unique<rpc::CalibrationService>(
      *s->store_, *s->jobs_, s->config_.auth, *s->limits_, s->tracker_.get());
  s->positioning_ = std::make_unique<rpc::PositioningService>(*s->store_, *s->tracker_,
                                                              s->config_.auth, *s->limits_);
  rpc::AdminService::RemoveStaleSnapshots(s->config_.store.path);  // the store's lock is ours now
  s->admin_ = std::make_unique<rpc::AdminService>(*s->store_, s->config_.auth);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  // gRPC's default SO_REUSEPORT lets a second server bind the same port and the kernel then
  // splits connections between the two at random; off, the second one fails to bind.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // A connection that has not finished its TLS and HTTP/2 handshake in 10 s is closed (gRPC's
  // default is 120 s): a slow or silent client holds a descriptor and buffers no longer.
  builder.AddChannelArgument(GRPC_ARG_SERVER_HANDSHAKE_TIMEOUT_MS, 10000);

  builder.AddListeningPort(address->ToString(), credentials, &s->port_);
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> recorders;
  recorders.push_back(edge::MethodRecorder());
  recorders.push_back(rpc::MalformedRequestInterceptor());
  recorders.push_back(std::make_unique<CallCounterFactory>(s->running_calls_));
  builder.experimental().SetInterceptorCreators(std::move(recorders));
  builder.SetMaxReceiveMessageSize(s->config_.max_message_bytes);
  if (s->config_.keepalive_time.count() > 0) {
    const int time_ms = static_cast<int>(s->config_.keepalive_time.count());
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, time_ms);
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS,
                               static_cast<int>(s->config_.keepalive_timeout.count()));
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
    // Clients may ping as often as the server does (uwb clients ping every 30 s) without being
    // told "too many pings".
    builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
                               std::min(time_ms, 10'000));
    builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 0);
  }
  builder.RegisterService(s->ingest_.get());
  builder.RegisterService(s->fleet_.get());
  builder.RegisterService(s->calibration_.get());
  builder.RegisterService(s->positioning_.get());
  builder.RegisterService(s->admin_.get());
  s->server_ = builder.BuildAndStart();
  if (s->server_ == nullptr || s->port_ == 0) {
    std::string why = edge::WhyCannotBind(*address);
    if (why.empty()) why = "gRPC could not bind it; see its log lines above";
    return absl::UnavailableError(
        absl::StrCat("cannot listen on --listen '", s->config_.listen, "': ", why));
  }
  s->health_thread_ = std::thread([raw = s.get()] { raw->WatchHealth(); });
  if (!s->config_.http.listen.empty()) {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(-1);  // the in-process calls of the HTTP routes
    absl::StatusOr<std::unique_ptr<http::HttpServer>> h = http::HttpServer::Start(
        s->config_.http, http_security,
        {s->server_->InProcessChannel(args), &s->config_.auth, s->tracker_.get(), s->store_.get(),
         &s->ingest_->counters(), s->limits_.get(), s->zones_.get(), MqttStatsOf(s->mqtt_.get())});
    if (!h.ok()) return h.status();
    s->http_ = std::move(*h);
  }
  Log(LogLevel::kInfo, "server.started",
      {{"listen", s->config_.listen},
       {"port", s->port_},
       {"db", s->config_.store.path},
       {"tls", s->config_.tls_cert_path.empty() ? "off" : "on"},
       {"auth", s->config_.auth.enabled() ? "tokens" : "OFF (--insecure-no-auth)"},
       {"open_files_limit", edge::OpenFilesLimit()},
       {"accept_guard", edge::AcceptGuard::active() ? "on" : "off"}});
  return s;
}

void UwbServer::WatchHealth() {
  grpc::HealthCheckServiceInterface* health = server_->GetHealthCheckService();
  bool serving = true;
  std::unique_lock lock(health_mu_);
  while (!health_cv_.wait_for(lock, config_.health_interval, [this] { return health_stop_; })) {
    lock.unlock();
    // What bursts freed (a connection storm's transports, a large reply) goes back to the
    // system: glibc keeps freed memory in its heaps until asked, and a server that was attacked
    // once would otherwise stay at its peak.
    malloc_trim(0);
    storage::StoreStats stats = store_->stats();
    // After a failure nothing else may write for a while (gateways back off): find out
    // whether the database takes writes again rather than waiting for them.
    if (stats.failing_writes > 0 && store_->ProbeWrite().ok()) stats = store_->stats();
    bool writes = stats.failing_writes == 0;
    if (absl::Status file = store_->CheckFileIdentity(); !file.ok()) {
      writes = false;
      if (!database_lost_) {
        database_lost_ = true;
        Log(LogLevel::kError, "server.database_lost", {{"error", std::string(file.message())}});
        if (config_.on_database_lost) config_.on_database_lost(file);
      }
    }
    // Out of descriptors, new connections are shed (edge/accept_guard.h): not ready, until a
    // few seconds pass without one shed and a descriptor is free.
    const bool descriptors = !edge::AcceptGuard::Exhausted(std::chrono::seconds(3));
    const bool ok = writes && descriptors;
    if (ok != serving) {
      serving = ok;
      if (health != nullptr) health->SetServingStatus(ok);
      const edge::AcceptGuardStats shed = edge::AcceptGuard::stats();
      if (ok) {
        Log(LogLevel::kInfo, "server.healthy",
            {{"reason", "the database takes writes and descriptors are free"}});
      } else if (!writes) {
        Log(LogLevel::kError, "server.unhealthy",
            {{"reason", "the database refuses writes"},
             {"failing_writes", stats.failing_writes},
             {"error", stats.last_write_error}});
      } else {
        Log(LogLevel::kError, "server.unhealthy",
            {{"reason",
              "out of file descriptors: new connections are closed at once (raise ulimit -n, "
              "or find who holds connections)"},
             {"connections_shed", shed.shed_total},
             {"open_files_limit", edge::OpenFilesLimit()}});
      }
    }
    lock.lock();
  }
}

void UwbServer::Shutdown(std::chrono::system_clock::time_point deadline) {
  if (shut_down_) return;
  shut_down_ = true;
  Log(LogLevel::kInfo, "server.draining");
  {
    std::lock_guard lock(health_mu_);
    health_stop_ = true;
  }
  health_cv_.notify_all();
  if (health_thread_.joinable()) health_thread_.join();
  if (http_) http_->Stop();  // feeds end and HTTP calls finish before the services stop
  // Live positions stop first, so position watchers end now rather than at the deadline; what
  // ingest commits from here on is stored but not positioned live. Ingest streams ack what
  // they have committed and end, so gateways do not hold the server until the deadline.
  tracker_->Stop();
  zones_->Stop();  // zone watchers end too
  ingest_->Drain();
  calibration_->StopWatches();
  // gRPC's Shutdown sends GOAWAY to every connection and waits until all are gone, but with
  // the sync API nothing polls an idle connection meanwhile, so its GOAWAY write completes
  // only when some timer wakes a poller: ~5 s per shutdown with any idle client channel
  // (measured; grpc/grpc#13429 describes the same stall). Once no call runs, disconnecting
  // what is left loses nothing, so a helper does that while Shutdown waits.
  std::thread closer([this, deadline] { CloseIdleConnections(deadline); });
  server_->Shutdown(deadline);
  grpc_shut_down_ = true;
  closer.join();
  server_->Wait();
  jobs_.reset();  // cancels running calibrations; their jobs end as cancelled
  if (absl::Status s = store_->Flush(); !s.ok()) {
    Log(LogLevel::kError, "server.flush_failed", {{"error", std::string(s.message())}});
  }
  zones_.reset();            // it watches the tracker
  if (mqtt_) mqtt_->Stop();  // publishes the last fixes (briefly), then "offline"
  mqtt_.reset();
  tracker_.reset();  // after the flush: commit callbacks may still offer to it
  const storage::StoreStats stats = store_->stats();
  Log(LogLevel::kInfo, "server.stopped",
      {{"samples_inserted", stats.samples_inserted},
       {"samples_duplicate", stats.samples_duplicate},
       {"batches_committed", stats.batches_committed}});
}

void UwbServer::CloseIdleConnections(std::chrono::system_clock::time_point deadline) {
  // Checked every 10 ms; repeated while Shutdown runs, because a connection may arrive between
  // a check and gRPC's own shutdown starting. Past the deadline gRPC cancels calls itself.
  while (!grpc_shut_down_ && std::chrono::system_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (*running_calls_ == 0 && !grpc_shut_down_) grpc_server_cancel_all_calls(server_->c_server());
  }
}

UwbServer::~UwbServer() {
  if (server_) Shutdown(std::chrono::system_clock::now());
}

}  // namespace uwb
