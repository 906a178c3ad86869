// The assembled uwb-server: opens the store, starts the calibration workers, registers the
// services (Ingest, Fleet, Calibration, Positioning, Admin, health, reflection) and listens. Used
// by main and, in-process, by the integration tests. Start and Shutdown from one thread; the
// services themselves are thread-safe.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/server.h"
#include "server/jobs/calibration_jobs.h"
#include "server/live/position_tracker.h"
#include "server/rpc/admin_service.h"
#include "server/rpc/auth.h"
#include "server/rpc/calibration_service.h"
#include "server/rpc/fleet_service.h"
#include "server/rpc/ingest_service.h"
#include "server/rpc/positioning_service.h"
#include "storage/store.h"

namespace uwb::rpc {

struct ServerConfig {
  std::string listen = "127.0.0.1:50051";  // host:port; port 0 picks a free one
  storage::StoreOptions store;
  std::string tls_cert_path;  // PEM; both set -> TLS, both empty -> plaintext
  std::string tls_key_path;
  Authorizer auth = Authorizer::AllowAll();
  IngestOptions ingest;
  jobs::JobsOptions jobs;
  live::TrackerOptions positioning;
  int max_message_bytes = 4 << 20;
};

class UwbServer {
 public:
  static absl::StatusOr<std::unique_ptr<UwbServer>> Start(ServerConfig config);
  ~UwbServer();

  int port() const { return port_; }
  storage::Store& store() { return *store_; }

  // Stops accepting calls, lets running calls finish until `deadline` (then cancels them),
  // cancels running calibrations, and commits every batch already handed to the store.
  // Idempotent.
  void Shutdown(std::chrono::system_clock::time_point deadline);

 private:
  UwbServer() = default;

  ServerConfig config_;
  std::unique_ptr<storage::Store> store_;
  std::unique_ptr<jobs::CalibrationJobs> jobs_;
  std::unique_ptr<live::PositionTracker> tracker_;
  std::unique_ptr<IngestService> ingest_;
  std::unique_ptr<FleetService> fleet_;
  std::unique_ptr<CalibrationService> calibration_;
  std::unique_ptr<PositioningService> positioning_;
  std::unique_ptr<AdminService> admin_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  bool shut_down_ = false;
};

}  // namespace uwb::rpc
