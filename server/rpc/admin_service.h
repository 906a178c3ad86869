// The Admin gRPC service: Backup snapshots the store into a temporary file next to the database
// (Store::Backup, ingest goes on), streams it in 1 MiB chunks with a SHA-256 at the end and
// deletes the file. Needs `operator`. Thread-safe (concurrent backups use their own files).
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "server/edge/auth.h"
#include "storage/store.h"
#include "uwb/v1/admin.grpc.pb.h"

namespace uwb::rpc {

class AdminService final : public v1::Admin::Service {
 public:
  AdminService(storage::Store& store, const edge::Authorizer& auth) : store_(store), auth_(auth) {}

  grpc::Status Backup(grpc::ServerContext* context, const v1::BackupRequest* request,
                      grpc::ServerWriter<v1::BackupChunk>* writer) override;

  static constexpr int64_t kChunkBytes = 1 << 20;

  // Deletes snapshots a killed server left next to `db_path` (`<db>.backup-*.tmp`). Only safe
  // while this server holds the database's lock: no other process can be streaming one.
  static void RemoveStaleSnapshots(const std::string& db_path);

 private:
  storage::Store& store_;
  const edge::Authorizer& auth_;
  std::atomic<int64_t> next_backup_{1};  // names the temporary files
};

}  // namespace uwb::rpc
