// The soak's full disk: the database's folder on a small tmpfs of its own, filled by a ballast
// file until a write fails with ENOSPC and freed again by deleting it. Needs root and a kernel
// that lets this process mount; Mount() says why not otherwise, and the soak goes on without.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace uwb::soak {

class DiskChaos {
 public:
  explicit DiskChaos(std::filesystem::path folder) : folder_(std::move(folder)) {}
  ~DiskChaos();  // frees the ballast and unmounts

  // Mounts a tmpfs of `size_mib` on the folder (created if missing); FAILED_PRECONDITION with
  // the reason (not root, mount refused) otherwise.
  absl::Status Mount(int64_t size_mib);
  bool mounted() const { return mounted_; }
  // Writes the ballast until the file system is full; the bytes written.
  absl::StatusOr<int64_t> Fill();
  void Free();
  void Unmount();

 private:
  std::filesystem::path folder_;
  bool mounted_ = false;
};

}  // namespace uwb::soak
