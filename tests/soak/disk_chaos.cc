#include "tests/soak/disk_chaos.h"

#include <fcntl.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

namespace uwb::soak {
namespace {

constexpr const char* kBallast = "ballast.bin";

}  // namespace

DiskChaos::~DiskChaos() { Unmount(); }

absl::Status DiskChaos::Mount(int64_t size_mib) {
  if (geteuid() != 0) return absl::FailedPreconditionError("not running as root");
  std::error_code error;
  std::filesystem::create_directories(folder_, error);
  if (error) {
    return absl::FailedPreconditionError(
        absl::StrCat("cannot create ", folder_.string(), ": ", error.message()));
  }
  const std::string options = absl::StrCat("size=", size_mib, "m,mode=0700");
  if (mount("tmpfs", folder_.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, options.c_str()) != 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("mount -t tmpfs on ", folder_.string(), " failed: ", std::strerror(errno)));
  }
  mounted_ = true;
  return absl::OkStatus();
}

absl::StatusOr<int64_t> DiskChaos::Fill() {
  const std::string path = (folder_ / kBallast).string();
  const int fd = open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
  if (fd < 0) {
    return absl::InternalError(absl::StrCat("cannot open ", path, ": ", std::strerror(errno)));
  }
  int64_t written = 0;
  // Large blocks first, then small ones for the last pages, so that nothing is left over.
  for (size_t block : {size_t{1} << 20, size_t{4096}, size_t{512}}) {
    const std::vector<char> zeros(block, 'x');
    for (;;) {
      const ssize_t n = write(fd, zeros.data(), zeros.size());
      if (n > 0) {
        written += n;
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && errno != ENOSPC) {
        const int saved = errno;
        close(fd);
        return absl::InternalError(absl::StrCat("writing ", path, ": ", std::strerror(saved)));
      }
      break;
    }
  }
  close(fd);
  return written;
}

void DiskChaos::Free() { unlink((folder_ / kBallast).c_str()); }

void DiskChaos::Unmount() {
  if (!mounted_) return;
  Free();
  umount2(folder_.c_str(), MNT_DETACH);
  mounted_ = false;
}

}  // namespace uwb::soak
