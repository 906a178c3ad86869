// What the Store's parts share: its options and clock, the writer and the reader pool. Owned by
// Store; the parts hold a pointer to it. Thread-safe (its members are).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "storage/calibrations.h"
#include "storage/fleet.h"
#include "storage/internal/db_file.h"
#include "storage/internal/reader_pool.h"
#include "storage/internal/writer.h"
#include "storage/positions.h"
#include "storage/samples.h"
#include "storage/store.h"
#include "storage/zones.h"

namespace uwb::storage::internal {

struct StoreContext {
  // First, so it is released last: after the writer and every reader connection closed.
  std::optional<DbFileLock> lock;
  std::string migration_backup_path;
  StoreOptions options;
  uint64_t file_device = 0, file_inode = 0;  // of the database file when opened
  std::function<int64_t()> now_ns;
  std::unique_ptr<ReaderPool> readers;
  std::unique_ptr<Writer> writer;
  FleetRegistry fleet{this};
  SampleReader samples{this};
  CalibrationStore calibrations{this};
  PositionStore positions{this};
  ZoneStore zones{this};
};

}  // namespace uwb::storage::internal
