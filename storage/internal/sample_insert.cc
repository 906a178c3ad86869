#include "storage/internal/sample_insert.h"

#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "server/core/ds_twr.h"
#include "server/core/status_macros.h"
#include "storage/internal/sample_key.h"

namespace uwb::storage::internal {
namespace {

// How late a resend of a seq-less sample stamped with the server's time may come and still be
// recognised across a lap boundary (clients that resend later stamp time_ns themselves).
constexpr int64_t kResendWindowNs = 5'000'000'000;

absl::Status BadSample(size_t index, const std::string& field, const std::string& value,
                       const std::string& expected) {
  return absl::InvalidArgumentError(absl::StrCat("sample ", index, ": ", field, " = '", value,
                                                 "' is not accepted; expected ", expected));
}

}  // namespace

std::optional<int32_t> KeyInterner::Cache::Find(const std::string& id) {
  if (auto it = hot_.find(id); it != hot_.end()) return it->second;
  auto it = cold_.find(id);
  if (it == cold_.end()) return std::nullopt;
  const int32_t key = it->second;
  cold_.erase(it);
  Insert(id, key);  // still in use: survives the next rotation
  return key;
}

void KeyInterner::Cache::Insert(const std::string& id, int32_t key) {
  if (hot_.size() >= half_) {
    // clear() of a large absl table frees its array, so the dropped generation's memory goes
    // back to the allocator rather than staying reserved at its high-water mark.
    cold_.clear();
    std::swap(hot_, cold_);
  }
  hot_.emplace(id, key);
}

void KeyInterner::Cache::Clear() {
  hot_.clear();
  cold_.clear();
}

namespace {

absl::StatusOr<int32_t> Intern(Connection& db, KeyInterner::Cache& cache,
                               const std::string& select_sql, const std::string& insert_sql,
                               const std::string& id, std::optional<int64_t> now_ns) {
  if (std::optional<int32_t> key = cache.Find(id)) return *key;
  UWB_ASSIGN_OR_RETURN(Statement * select, db.Prepare(select_sql));
  select->Bind(1, id);
  UWB_ASSIGN_OR_RETURN(bool found, select->Step("look up key of '" + id + "'"));
  int64_t key = found ? select->Int(0) : 0;
  select->Reset();
  if (!found) {
    UWB_ASSIGN_OR_RETURN(Statement * insert, db.Prepare(insert_sql));
    insert->Bind(1, id);
    if (now_ns) insert->Bind(2, *now_ns);
    UWB_RETURN_IF_ERROR(insert->Run("create key of '" + id + "'"));
    key = sqlite3_last_insert_rowid(db.get());
  }
  if (key <= 0 || key > std::numeric_limits<int32_t>::max()) {
    return absl::InternalError(absl::StrCat("key ", key, " of '", id, "' is out of range"));
  }
  cache.Insert(id, static_cast<int32_t>(key));
  return static_cast<int32_t>(key);
}

}  // namespace

absl::Status ValidateBatch(const IngestBatch& batch) {
  if (batch.gateway.empty()) {
    return absl::InvalidArgumentError(
        "batch gateway = '' is not accepted; expected the sending gateway's id");
  }
  for (size_t k = 0; k < batch.samples.size(); ++k) {
    const RangingSample& s = batch.samples[k];
    if (s.initiator.empty()) return BadSample(k, "initiator", "", "a device id");
    if (s.responder.empty()) return BadSample(k, "responder", "", "a device id");
    if (!s.gateway.empty() && s.gateway != batch.gateway) {
      return BadSample(k, "gateway", s.gateway,
                       absl::StrCat("empty or the batch's gateway '", batch.gateway, "'"));
    }
    const std::pair<const char*, uint64_t> stamps[] = {
        {"poll_tx", s.timestamps.poll_tx},   {"poll_rx", s.timestamps.poll_rx},
        {"resp_tx", s.timestamps.resp_tx},   {"resp_rx", s.timestamps.resp_rx},
        {"final_tx", s.timestamps.final_tx}, {"final_rx", s.timestamps.final_rx}};
    for (const auto& [name, value] : stamps) {
      if (!IsTimestamp(value)) {
        return BadSample(k, name, absl::StrCat(value), "a 40-bit tick count (< 2^40)");
      }
    }
    if (s.seq && *s.seq > kMaxGatewaySeq) {
      return BadSample(k, "seq", absl::StrCat(*s.seq), "0 to 2^62 - 1, or none");
    }
    if (s.rx_power_dbm && !std::isfinite(*s.rx_power_dbm)) {
      return BadSample(k, "rx_power_dbm", absl::StrCat(*s.rx_power_dbm), "a finite dBm value");
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<int32_t> KeyInterner::Device(const std::string& id) {
  return Intern(db_, devices_, "SELECT key FROM device_keys WHERE id = ?1",
                "INSERT INTO device_keys (id) VALUES (?1)", id, std::nullopt);
}

absl::StatusOr<int32_t> KeyInterner::Gateway(const std::string& id, int64_t now_ns) {
  return Intern(db_, gateways_, "SELECT key FROM gateways WHERE id = ?1",
                "INSERT INTO gateways (id, created_ns) VALUES (?1, ?2)", id, now_ns);
}

absl::StatusOr<int64_t*> KeyInterner::MaxSeq(int32_t gateway) {
  if (auto it = max_seq_.find(gateway); it != max_seq_.end()) return &it->second;
  if (max_seq_.size() >= capacity_) max_seq_.clear();  // a cache: re-read when needed
  UWB_ASSIGN_OR_RETURN(Statement * select,
                       db_.Prepare("SELECT max(seq) FROM samples WHERE gateway = ?1 AND seq < ?2"));
  select->Bind(1, int64_t{gateway});
  select->Bind(2, static_cast<int64_t>(kDerivedSeqBit));
  UWB_ASSIGN_OR_RETURN(bool found, select->Step("look up the highest seq of a gateway"));
  const int64_t max_seq = found ? select->Int(0) : 0;  // max() of no rows is NULL, read as 0
  select->Reset();
  return &max_seq_.emplace(gateway, max_seq).first->second;
}

void KeyInterner::Clear() {
  devices_.Clear();
  gateways_.Clear();
  max_seq_.clear();
}

absl::StatusOr<IngestResult> InsertBatch(Connection& db, KeyInterner& keys,
                                         const IngestBatch& batch, int64_t submit_ns,
                                         int64_t now_ns) {
  UWB_ASSIGN_OR_RETURN(const int32_t gateway, keys.Gateway(batch.gateway, now_ns));
  UWB_ASSIGN_OR_RETURN(Statement * insert, db.Prepare(kInsertSampleSql));
  UWB_ASSIGN_OR_RETURN(Statement * same_seq,
                       db.Prepare("SELECT count(*) FROM samples WHERE gateway = ?1 AND seq = ?2"));
  UWB_ASSIGN_OR_RETURN(
      Statement * stored_as,
      db.Prepare("SELECT 1 FROM samples WHERE gateway = ?1 AND seq = ?2 AND content_hash = ?3"));
  UWB_ASSIGN_OR_RETURN(int64_t* const max_seq, keys.MaxSeq(gateway));
  IngestResult result;
  // Consecutive samples usually repeat the pair: skip the hash lookups then.
  const std::string* last_initiator = nullptr;
  const std::string* last_responder = nullptr;
  int32_t initiator = 0, responder = 0;
  for (const RangingSample& s : batch.samples) {
    if (last_initiator == nullptr || *last_initiator != s.initiator) {
      UWB_ASSIGN_OR_RETURN(initiator, keys.Device(s.initiator));
      last_initiator = &s.initiator;
    }
    if (last_responder == nullptr || *last_responder != s.responder) {
      UWB_ASSIGN_OR_RETURN(responder, keys.Device(s.responder));
      last_responder = &s.responder;
    }
    const DsTwrTimestamps& t = s.timestamps;
    const int64_t time_ns = s.time_ns.value_or(submit_ns);
    const int64_t seq = s.seq ? static_cast<int64_t>(*s.seq) : DerivedSeq(time_ns, t.poll_tx);
    const int64_t content_hash = ContentHash(initiator, responder, t);
    if (!s.seq) {
      // A resend stamped with a later server time may sit one lap on (the unique key catches
      // the same lap itself): look there only near a lap's start, for resends up to 5 s late.
      if (std::optional<int64_t> previous = PreviousLapSeq(time_ns, t.poll_tx, kResendWindowNs)) {
        stored_as->Bind(1, int64_t{gateway});
        stored_as->Bind(2, *previous);
        stored_as->Bind(3, content_hash);
        UWB_ASSIGN_OR_RETURN(bool found, stored_as->Step("look for a resent exchange"));
        stored_as->Reset();
        if (found) {
          ++result.duplicates;
          continue;
        }
      }
    }
    insert->Bind(1, int64_t{gateway});
    insert->Bind(2, seq);
    insert->Bind(3, int64_t{initiator});
    insert->Bind(4, int64_t{responder});
    insert->Bind(5, time_ns);
    insert->Bind(6, static_cast<int64_t>(t.poll_tx));
    insert->Bind(7, static_cast<int64_t>(t.poll_rx));
    insert->Bind(8, static_cast<int64_t>(t.resp_tx));
    insert->Bind(9, static_cast<int64_t>(t.resp_rx));
    insert->Bind(10, static_cast<int64_t>(t.final_tx));
    insert->Bind(11, static_cast<int64_t>(t.final_rx));
    insert->Bind(12, AdsTofTicks(ComputeIntervals(t)));
    insert->Bind(13, s.rx_power_dbm);
    insert->Bind(14, content_hash);
    const int rc = sqlite3_step(insert->get());
    if (rc != SQLITE_DONE) {
      absl::Status status = SqliteStatus(db.get(), rc, "insert sample");
      sqlite3_reset(insert->get());
      return status;
    }
    sqlite3_reset(insert->get());
    // DO NOTHING leaves changes() at 0: this very exchange is already stored.
    if (sqlite3_changes(db.get()) == 0) {
      ++result.duplicates;
      continue;
    }
    ++result.inserted;
    if (!s.seq) continue;  // a derived seq says nothing about the gateway's numbering
    if (seq <= *max_seq) {
      same_seq->Bind(1, int64_t{gateway});
      same_seq->Bind(2, seq);
      UWB_ASSIGN_OR_RETURN(bool found, same_seq->Step("count samples of a seq"));
      if (found && same_seq->Int(0) > 1) ++result.reused_seq;
      same_seq->Reset();
    } else {
      *max_seq = seq;
    }
  }
  return result;
}

}  // namespace uwb::storage::internal
