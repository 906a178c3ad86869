#include "client/backup.h"

#include <errno.h>
#include <fcntl.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"
#include "server/util/sha256.h"
#include "server/wire/status.h"
#include "uwb/v1/admin.grpc.pb.h"

namespace uwb::client {
namespace {

std::string FolderOf(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  return parent.empty() ? "." : parent.string();
}

absl::Status ErrnoError(const std::string& what, const std::string& path) {
  return absl::UnavailableError(absl::StrCat(what, " '", path, "': ", std::strerror(errno)));
}

// Owns FILE.partial until it is renamed; removes it on every early return.
class PartialFile {
 public:
  explicit PartialFile(std::string path) : path_(std::move(path)) {}
  ~PartialFile() {
    if (fd_ >= 0) close(fd_);
    if (!renamed_) unlink(path_.c_str());
  }
  absl::Status Open() {
    // 0600: a backup holds the whole site's data.
    fd_ = open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    return fd_ >= 0 ? absl::OkStatus() : ErrnoError("cannot create", path_);
  }
  absl::Status Write(const std::string& bytes) {
    for (size_t done = 0; done < bytes.size();) {
      const ssize_t n = write(fd_, bytes.data() + done, bytes.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) return ErrnoError("cannot write", path_);
      done += static_cast<size_t>(n);
    }
    return absl::OkStatus();
  }
  absl::Status SyncAndRename(const std::string& target) {
    if (fsync(fd_) != 0) return ErrnoError("cannot fsync", path_);
    close(fd_);
    fd_ = -1;
    if (rename(path_.c_str(), target.c_str()) != 0) return ErrnoError("cannot rename", path_);
    renamed_ = true;
    // The rename itself is durable only once the folder is synced.
    const std::string folder = FolderOf(target);
    const int dir = open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dir < 0) return ErrnoError("cannot open folder", folder);
    const int rc = fsync(dir);
    close(dir);
    return rc == 0 ? absl::OkStatus() : ErrnoError("cannot fsync folder", folder);
  }

 private:
  std::string path_;
  int fd_ = -1;
  bool renamed_ = false;
};

absl::Status Broken(const std::string& what) {
  return absl::DataLossError(absl::StrCat("backup stream ", what, "; nothing was written"));
}

}  // namespace

absl::StatusOr<BackupSummary> DownloadBackup(const Connection& connection, const std::string& path,
                                             bool overwrite) {
  std::error_code error;
  if (!overwrite && std::filesystem::exists(path, error)) {
    return absl::AlreadyExistsError(absl::StrCat(
        "'", path, "' already exists; choose a new file or pass --force to replace it"));
  }
  UWB_ASSIGN_OR_RETURN(std::shared_ptr<grpc::Channel> channel, MakeChannel(connection));
  auto stub = v1::Admin::NewStub(channel);
  PartialFile partial(path + ".partial");
  UWB_RETURN_IF_ERROR(partial.Open());

  grpc::ClientContext context;
  AttachToken(connection, context);
  std::unique_ptr<grpc::ClientReader<v1::BackupChunk>> reader =
      stub->Backup(&context, v1::BackupRequest());
  BackupSummary summary;
  summary.path = path;
  Sha256 sha;
  int64_t received = 0;
  bool have_info = false, have_checksum = false;
  absl::Status local;
  v1::BackupChunk chunk;
  while (local.ok() && reader->Read(&chunk)) {
    if (chunk.has_info()) {
      if (have_info) local = Broken("sent its summary twice");
      have_info = true;
      summary.bytes = chunk.info().total_bytes();
      summary.schema_version = chunk.info().schema_version();
      summary.samples = chunk.info().samples();
      summary.calibration_jobs = chunk.info().calibration_jobs();
      summary.devices = chunk.info().devices();
      summary.snapshot_ns = chunk.info().snapshot_ns();
    }
    if (!chunk.data().empty()) {
      if (!have_info || have_checksum || chunk.offset() != received) {
        local = Broken(absl::StrCat("has a chunk at offset ", chunk.offset(), " where ", received,
                                    " was expected"));
        break;
      }
      sha.Update(chunk.data());
      received += static_cast<int64_t>(chunk.data().size());
      ++summary.chunks;
      local = partial.Write(chunk.data());
    }
    if (!chunk.sha256_hex().empty()) {
      have_checksum = true;
      summary.sha256_hex = chunk.sha256_hex();
    }
  }
  if (!local.ok()) {
    context.TryCancel();
    // Cancelled by us, so CANCELLED is expected; anything else the server said is added.
    if (grpc::Status s = reader->Finish();
        !s.ok() && s.error_code() != grpc::StatusCode::CANCELLED) {
      return absl::Status(local.code(),
                          absl::StrCat(local.message(), "; the server said: ", s.error_message()));
    }
    return local;
  }
  if (grpc::Status s = reader->Finish(); !s.ok()) return wire::FromGrpcStatus(s);
  if (!have_info || !have_checksum) return Broken("ended without its summary or checksum");
  if (received != summary.bytes) {
    return Broken(absl::StrCat("delivered ", received, " bytes of ", summary.bytes));
  }
  if (sha.HexDigest() != summary.sha256_hex) {
    return Broken(absl::StrCat("does not match its SHA-256 ", summary.sha256_hex));
  }
  UWB_RETURN_IF_ERROR(partial.SyncAndRename(path));
  return summary;
}

}  // namespace uwb::client
