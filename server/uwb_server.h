// The assembled uwb-server: opens the store, starts the calibration workers, registers the
// services (Ingest, Fleet, Calibration, Positioning, Admin, health, reflection) and listens
// (and serves HTTP when configured). Used by main and, in-process, by the integration tests. The
// zone monitor is reachable for wiring listeners (zone_monitor()). Start and Shutdown from one
// thread; the services themselves are thread-safe.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "grpcpp/server.h"
#include "server/edge/auth.h"
#include "server/edge/stream_limits.h"
#include "server/http/http_server.h"
#include "server/jobs/calibration_jobs.h"
#include "server/live/position_tracker.h"
#include "server/mqtt/publisher.h"
#include "server/rpc/admin_service.h"
#include "server/rpc/calibration_service.h"
#include "server/rpc/fleet_service.h"
#include "server/rpc/ingest_service.h"
#include "server/rpc/positioning_service.h"
#include "server/zones/zone_monitor.h"
#include "storage/store.h"

namespace uwb {

struct ServerConfig {
  std::string listen = "127.0.0.1:50051";  // host:port or [ipv6]:port; port 0 picks a free one
  // Plaintext on a non-loopback address sends tokens and samples in the clear to the network;
  // refused unless this is set (then a warning is logged).
  bool allow_insecure_remote = false;
  storage::StoreOptions store;
  std::string tls_cert_path;  // PEM; both set -> TLS, both empty -> plaintext
  std::string tls_key_path;
  edge::Authorizer auth = edge::Authorizer::AllowAll();
  rpc::IngestOptions ingest;
  edge::StreamLimitOptions stream_limits;
  // HTTP/2 keepalive: a peer that does not answer a ping within keepalive_timeout is dropped,
  // so a vanished gateway or dashboard frees its stream. 0 disables the pings.
  std::chrono::milliseconds keepalive_time{std::chrono::seconds(30)};
  std::chrono::milliseconds keepalive_timeout{std::chrono::seconds(10)};
  // How often the store is checked for failing writes (health NOT_SERVING until they succeed).
  std::chrono::milliseconds health_interval{std::chrono::seconds(1)};
  // Called once, on the health thread, when the database file was removed or replaced under
  // the server (it is NOT_SERVING from then on): uwb-server stops, exit 1. Empty: only that.
  std::function<void(const absl::Status& why)> on_database_lost;
  jobs::JobsOptions jobs;
  live::TrackerOptions positioning;
  zones::ZoneMonitorOptions zones;  // hysteresis and dwell of zone events
  // The MQTT feed; none: off (no --mqtt-url).
  std::optional<mqtt::MqttOptions> mqtt;
  int max_message_bytes = 4 << 20;
  // The HTTP/JSON listener (--http-listen; off when empty), with the TLS files and
  // allow_insecure_remote above.
  http::HttpOptions http;
};

class UwbServer {
 public:
  static absl::StatusOr<std::unique_ptr<UwbServer>> Start(ServerConfig config);
  ~UwbServer();

  int port() const { return port_; }
  int http_port() const { return http_ ? http_->port() : 0; }  // 0: no HTTP listener
  storage::Store& store() { return *store_; }
  // Zone events: add listeners (e.g. a publisher) here, after Start.
  zones::ZoneMonitor& zone_monitor() { return *zones_; }
  // The MQTT publisher, null when MQTT is off: zone events go through PublishZoneEvent.
  mqtt::MqttPublisher* mqtt() { return mqtt_.get(); }
  live::PositionTracker& tracker() { return *tracker_; }  // live positions (tests, benchmarks)
  const edge::StreamLimits& stream_limits() const { return *limits_; }  // slots held now (tests)

  // Stops accepting calls, lets running calls finish until `deadline` (then cancels them),
  // cancels running calibrations, and commits every batch already handed to the store.
  // Idempotent.
  void Shutdown(std::chrono::system_clock::time_point deadline);

 private:
  UwbServer() = default;

  void WatchHealth();
  // Runs beside grpc::Server::Shutdown: once no call is running, closes the connections left
  // (idle channels), which gRPC would otherwise wait for (see Shutdown in server.cc).
  void CloseIdleConnections(std::chrono::system_clock::time_point deadline);

  ServerConfig config_;
  std::unique_ptr<storage::Store> store_;
  std::unique_ptr<edge::StreamLimits> limits_;
  std::unique_ptr<jobs::CalibrationJobs> jobs_;
  std::unique_ptr<live::PositionTracker> tracker_;
  std::unique_ptr<zones::ZoneMonitor> zones_;  // watches tracker_
  std::unique_ptr<mqtt::MqttPublisher> mqtt_;  // a tracker watcher: destroyed before it
  std::unique_ptr<rpc::IngestService> ingest_;
  std::unique_ptr<rpc::FleetService> fleet_;
  std::unique_ptr<rpc::CalibrationService> calibration_;
  std::unique_ptr<rpc::PositioningService> positioning_;
  std::unique_ptr<rpc::AdminService> admin_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<http::HttpServer> http_;
  // Calls running now (a server interceptor counts them), shared with the interceptors.
  std::shared_ptr<std::atomic<int>> running_calls_ = std::make_shared<std::atomic<int>>(0);
  std::atomic<bool> grpc_shut_down_{false};
  int port_ = 0;
  bool shut_down_ = false;

  std::mutex health_mu_;
  std::condition_variable health_cv_;
  bool health_stop_ = false;
  std::thread health_thread_;   // NOT_SERVING while the database refuses writes
  bool database_lost_ = false;  // the health thread's own
};

}  // namespace uwb
