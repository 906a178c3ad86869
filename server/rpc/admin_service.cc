#include "server/rpc/admin_service.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "server/util/log.h"
#include "server/util/sha256.h"
#include "server/wire/status.h"

namespace uwb::rpc {
namespace {

// Removes the snapshot however the call ends (client gone, write error, success).
class TempFile {
 public:
  explicit TempFile(std::string path) : path_(std::move(path)) {}
  ~TempFile() {
    std::error_code ignored;
    std::filesystem::remove(path_, ignored);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

std::string SnapshotPrefix(const std::string& db_path) { return db_path + ".backup-"; }

}  // namespace

void AdminService::RemoveStaleSnapshots(const std::string& db_path) {
  const std::filesystem::path db(db_path);
  const std::filesystem::path folder = db.has_parent_path() ? db.parent_path() : ".";
  const std::string prefix = db.filename().string() + ".backup-";
  std::error_code error;
  for (const auto& entry : std::filesystem::directory_iterator(folder, error)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(prefix, 0) != 0 || name.size() < 4 || name.substr(name.size() - 4) != ".tmp") {
      continue;
    }
    std::error_code ignored;
    if (std::filesystem::remove(entry.path(), ignored)) {
      Log(LogLevel::kInfo, "admin.stale_snapshot_removed", {{"file", entry.path().string()}});
    }
  }
}

grpc::Status AdminService::Backup(grpc::ServerContext* context, const v1::BackupRequest*,
                                  grpc::ServerWriter<v1::BackupChunk>* writer) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  // Next to the database: same file system (room is checked where the data is), and the folder
  // is one the store can already write.
  TempFile snapshot(absl::StrCat(SnapshotPrefix(store_.options().path), getpid(), "-",
                                 next_backup_.fetch_add(1), ".tmp"));
  const int64_t snapshot_ns = absl::GetCurrentTimeNanos();
  absl::StatusOr<storage::BackupInfo> info = store_.Backup(snapshot.path());
  if (!info.ok()) return wire::ToGrpcStatus(info.status());

  v1::BackupChunk first;
  v1::BackupInfo* out = first.mutable_info();
  out->set_total_bytes(info->bytes);
  out->set_schema_version(static_cast<int32_t>(info->schema_version));
  out->set_samples(info->samples);
  out->set_calibration_jobs(info->calibration_jobs);
  out->set_devices(info->devices);
  out->set_snapshot_ns(snapshot_ns);
  if (!writer->Write(first)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");

  std::ifstream in(snapshot.path(), std::ios::binary);
  Sha256 sha;
  std::string buffer(kChunkBytes, '\0');
  int64_t offset = 0;
  while (in) {
    in.read(buffer.data(), kChunkBytes);
    const std::streamsize n = in.gcount();
    if (n <= 0) break;
    v1::BackupChunk chunk;
    chunk.set_data(buffer.data(), static_cast<size_t>(n));
    chunk.set_offset(offset);
    sha.Update(chunk.data());
    offset += n;
    if (!writer->Write(chunk)) {
      return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
    }
  }
  if (offset != info->bytes) {
    return grpc::Status(grpc::StatusCode::INTERNAL,
                        absl::StrCat("backup snapshot '", snapshot.path(), "' read ", offset,
                                     " bytes of ", info->bytes));
  }
  v1::BackupChunk last;
  last.set_offset(offset);
  last.set_sha256_hex(sha.HexDigest());
  if (!writer->Write(last)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
  Log(LogLevel::kInfo, "admin.backup",
      {{"by", who->name},
       {"bytes", info->bytes},
       {"samples", info->samples},
       {"calibration_jobs", info->calibration_jobs}});
  return grpc::Status::OK;
}

}  // namespace uwb::rpc
