// Helpers shared by the storage tests: a temporary folder removed at the end of each test,
// synthetic but plausible samples, and raw SQLite access for inspecting files.
#pragma once

#include <sqlite3.h>
#include <stdlib.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "server/core/dw1000_time.h"
#include "server/core/ranging_sample.h"
#include "storage/store.h"

namespace uwb::storage::test {

// A store on the file `path` with the default options.
inline absl::StatusOr<std::unique_ptr<Store>> OpenAt(const std::string& path) {
  StoreOptions options;
  options.path = path;
  return Store::Open(options);
}

class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "uwb_storage_XXXXXX").string();
    path_ = mkdtemp(pattern.data());
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

// A DS-TWR exchange at about `distance_m` with 300/500 us replies and the default antenna
// delays, on clocks starting at offsets derived from `n` (so every sample differs).
inline RangingSample MakeSample(const std::string& initiator, const std::string& responder,
                                int64_t time_ns, std::optional<uint64_t> seq,
                                const std::string& gateway = "", uint64_t n = 0) {
  const int64_t flight = static_cast<int64_t>(MetersToTicks(2.0));
  const int64_t delay = 65744;  // T_dAB of two default devices
  const int64_t reply1 =
      static_cast<int64_t>(SecondsToTicks(300e-6)) + static_cast<int64_t>(n % 97);
  const int64_t reply2 =
      static_cast<int64_t>(SecondsToTicks(500e-6)) + static_cast<int64_t>(n % 89);
  const uint64_t a0 = (0x123456789ull + n * 7919ull * 1000003ull) & kTimestampMask;
  const uint64_t b0 = (0xABCDEF012ull + n * 104729ull * 999983ull) & kTimestampMask;
  RangingSample s;
  s.initiator = initiator;
  s.responder = responder;
  s.timestamps.poll_tx = a0;
  s.timestamps.poll_rx = b0;
  s.timestamps.resp_tx = AddTicks(b0, reply1);
  s.timestamps.resp_rx = AddTicks(a0, reply1 + 2 * flight + delay);
  s.timestamps.final_tx = AddTicks(s.timestamps.resp_rx, reply2);
  s.timestamps.final_rx = AddTicks(s.timestamps.resp_tx, reply2 + 2 * flight + delay);
  s.time_ns = time_ns;
  s.gateway = gateway;
  s.seq = seq;
  s.rx_power_dbm = -80.0 - static_cast<double>(n % 10);
  return s;
}

// `count` samples cycling over the pairs of `devices`, seq first_seq.., 10 ms apart.
inline std::vector<RangingSample> MakeSamples(const std::vector<std::string>& devices, int count,
                                              uint64_t first_seq,
                                              int64_t start_ns = 1'000'000'000'000) {
  std::vector<std::pair<std::string, std::string>> pairs;
  for (size_t i = 0; i < devices.size(); ++i) {
    for (size_t j = 0; j < devices.size(); ++j) {
      if (i != j) pairs.emplace_back(devices[i], devices[j]);
    }
  }
  std::vector<RangingSample> out;
  for (int k = 0; k < count; ++k) {
    const uint64_t seq = first_seq + static_cast<uint64_t>(k);
    const auto& [a, b] = pairs[seq % pairs.size()];
    out.push_back(
        MakeSample(a, b, start_ns + static_cast<int64_t>(seq) * 10'000'000, seq, "", seq));
  }
  return out;
}

inline std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

inline void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Raw connection for building and inspecting files behind the store's back.
class RawDb {
 public:
  explicit RawDb(const std::string& path, int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) {
    EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db_, flags, nullptr), SQLITE_OK) << path;
    sqlite3_busy_timeout(db_, 10000);
  }
  ~RawDb() { sqlite3_close(db_); }
  sqlite3* get() const { return db_; }
  void Exec(const std::string& sql) {
    char* error = nullptr;
    ASSERT_EQ(sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
        << sql << ": " << (error ? error : "");
  }
  // First column of the first row as text ("" when no row).
  std::string Query(const std::string& sql) {
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK)
        << sql << ": " << sqlite3_errmsg(db_);
    std::string value;
    if (stmt != nullptr && sqlite3_step(stmt) == SQLITE_ROW) {
      const unsigned char* text = sqlite3_column_text(stmt, 0);
      value = text ? reinterpret_cast<const char*>(text) : "NULL";
    }
    sqlite3_finalize(stmt);
    return value;
  }

 private:
  sqlite3* db_ = nullptr;
};

}  // namespace uwb::storage::test
