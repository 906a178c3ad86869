// Turning an IngestBatch into sample rows: validation (on the submitting thread, so many
// gateways validate in parallel) and the insert itself (on the writer thread, inside the
// writer's transaction). The INSERT text is shared with the benchmark's bare-SQLite baseline
// so both write exactly the same rows. Thread-compatible; KeyInterner is writer-thread only.
#pragma once

#include <algorithm>
#include <cstdint>
#include <optional>
#include <string>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "storage/ingest.h"
#include "storage/internal/sqlite.h"

namespace uwb::storage::internal {

// Parameters: 1 gateway, 2 seq, 3 initiator, 4 responder, 5 time_ns, 6-11 the timestamps in
// DsTwrTimestamps order, 12 ads_tof_ticks, 13 rx_power_dbm, 14 content_hash. A conflict on the
// whole dedupe key (sample_key.h) is a resend of the same exchange.
inline constexpr char kInsertSampleSql[] =
    "INSERT INTO samples (gateway, seq, initiator, responder, time_ns, poll_tx, poll_rx, "
    "resp_tx, resp_rx, final_tx, final_rx, ads_tof_ticks, rx_power_dbm, content_hash) "
    "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14) "
    "ON CONFLICT (gateway, seq, content_hash) DO NOTHING";

// INVALID_ARGUMENT naming the sample index, the field and its value.
absl::Status ValidateBatch(const IngestBatch& batch);

// Maps device and gateway ids to their integer keys, creating them on first use. Caches, so
// after a rollback the cache must be Clear()ed (a rolled-back key may be reused).
// Each cache holds at most `capacity` ids, so ids invented by a gateway cannot grow memory
// without bound: it is only a cache in front of an indexed SELECT, so whatever it forgets is
// looked up again and gets the same key. Two generations approximate LRU cheaply: when the hot
// one holds capacity / 2 ids it becomes the cold one (the old cold is dropped), and a hit in the
// cold one moves back to hot, so ids in steady use survive any number of one-off ids.
class KeyInterner {
 public:
  static constexpr size_t kDefaultCapacity = 64 * 1024;

  explicit KeyInterner(Connection& db, size_t capacity = kDefaultCapacity)
      : db_(db), capacity_(capacity) {}
  absl::StatusOr<int32_t> Device(const std::string& id);
  // A new gateway is registered with created_ns = now_ns.
  absl::StatusOr<int32_t> Gateway(const std::string& id, int64_t now_ns);
  // The highest gateway-given seq stored for `gateway` (0 if none), loaded once and then kept
  // up to date by InsertBatch: a seq above it cannot have been used before, so only seqs at or
  // below it need the look-up that detects a reused seq. Overestimating only costs look-ups.
  absl::StatusOr<int64_t*> MaxSeq(int32_t gateway);
  void Clear();

  // Ids cached now (both generations of both caches); for tests and stats.
  size_t cached_devices() const { return devices_.size(); }
  size_t cached_gateways() const { return gateways_.size(); }

  // One id -> key cache of at most `capacity` (>= 2) entries.
  class Cache {
   public:
    explicit Cache(size_t capacity) : half_(std::max<size_t>(1, capacity / 2)) {}
    std::optional<int32_t> Find(const std::string& id);
    void Insert(const std::string& id, int32_t key);
    void Clear();
    size_t size() const { return hot_.size() + cold_.size(); }

   private:
    const size_t half_;
    absl::flat_hash_map<std::string, int32_t> hot_;
    absl::flat_hash_map<std::string, int32_t> cold_;
  };

 private:
  Connection& db_;
  const size_t capacity_;
  Cache devices_{capacity_};
  Cache gateways_{capacity_};
  absl::flat_hash_map<int32_t, int64_t> max_seq_;  // at most capacity_ gateways, then cleared
};

// Inserts a validated batch; samples without time_ns get `submit_ns`. Must run inside a
// transaction on the writer's connection.
absl::StatusOr<IngestResult> InsertBatch(Connection& db, KeyInterner& keys,
                                         const IngestBatch& batch, int64_t submit_ns,
                                         int64_t now_ns);

}  // namespace uwb::storage::internal
