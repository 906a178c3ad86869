#include "server/rpc/server.h"

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "grpcpp/security/server_credentials.h"
#include "grpcpp/server_builder.h"
#include "server/util/log.h"

namespace uwb::rpc {
namespace {

absl::StatusOr<std::string> ReadFile(const std::string& path, const char* what) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read the ", what, " '", path, "'"));
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials(const ServerConfig& c) {
  if (c.tls_cert_path.empty() && c.tls_key_path.empty()) {
    return grpc::InsecureServerCredentials();
  }
  if (c.tls_cert_path.empty() || c.tls_key_path.empty()) {
    return absl::InvalidArgumentError("TLS needs both --tls-cert and --tls-key");
  }
  absl::StatusOr<std::string> cert = ReadFile(c.tls_cert_path, "TLS certificate");
  if (!cert.ok()) return cert.status();
  absl::StatusOr<std::string> key = ReadFile(c.tls_key_path, "TLS key");
  if (!key.ok()) return key.status();
  grpc::SslServerCredentialsOptions options;
  options.pem_key_cert_pairs.push_back({*key, *cert});
  return grpc::SslServerCredentials(options);
}

}  // namespace

absl::StatusOr<std::unique_ptr<UwbServer>> UwbServer::Start(ServerConfig config) {
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials = Credentials(config);
  if (!credentials.ok()) return credentials.status();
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
  s->ingest_ = std::make_unique<IngestService>(*s->store_, s->config_.auth, s->config_.ingest,
                                               s->tracker_.get());
  s->fleet_ = std::make_unique<FleetService>(*s->store_, s->config_.auth, s->tracker_.get());
  s->jobs_ = std::make_unique<jobs::CalibrationJobs>(*s->store_, s->config_.jobs);
  s->calibration_ = std::make_unique<CalibrationService>(*s->store_, *s->jobs_, s->config_.auth,
                                                         s->tracker_.get());
  s->positioning_ = std::make_unique<PositioningService>(*s->store_, *s->tracker_, s->config_.auth);
  AdminService::RemoveStaleSnapshots(s->config_.store.path);  // the store's lock is ours now
  s->admin_ = std::make_unique<AdminService>(*s->store_, s->config_.auth);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(s->config_.listen, *credentials, &s->port_);
  builder.SetMaxReceiveMessageSize(s->config_.max_message_bytes);
  builder.RegisterService(s->ingest_.get());
  builder.RegisterService(s->fleet_.get());
  builder.RegisterService(s->calibration_.get());
  builder.RegisterService(s->positioning_.get());
  builder.RegisterService(s->admin_.get());
  s->server_ = builder.BuildAndStart();
  if (s->server_ == nullptr || s->port_ == 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot listen on '", s->config_.listen,
                     "': address in use, not local, or malformed (expected host:port)"));
  }
  Log(LogLevel::kInfo, "server.started",
      {{"listen", s->config_.listen},
       {"port", s->port_},
       {"db", s->config_.store.path},
       {"tls", s->config_.tls_cert_path.empty() ? "off" : "on"},
       {"auth", s->config_.auth.enabled() ? "tokens" : "OFF (--insecure-no-auth)"}});
  return s;
}

void UwbServer::Shutdown(std::chrono::system_clock::time_point deadline) {
  if (shut_down_) return;
  shut_down_ = true;
  Log(LogLevel::kInfo, "server.draining");
  // Live positions stop first, so position watchers end now rather than at the deadline; what
  // ingest commits from here on is stored but not positioned live.
  tracker_->Stop();
  server_->Shutdown(deadline);
  server_->Wait();
  jobs_.reset();  // cancels running calibrations; their jobs end as cancelled
  if (absl::Status s = store_->Flush(); !s.ok()) {
    Log(LogLevel::kError, "server.flush_failed", {{"error", std::string(s.message())}});
  }
  tracker_.reset();  // after the flush: commit callbacks may still offer to it
  const storage::StoreStats stats = store_->stats();
  Log(LogLevel::kInfo, "server.stopped",
      {{"samples_inserted", stats.samples_inserted},
       {"samples_duplicate", stats.samples_duplicate},
       {"batches_committed", stats.batches_committed}});
}

UwbServer::~UwbServer() {
  if (server_) Shutdown(std::chrono::system_clock::now());
}

}  // namespace uwb::rpc
