#include "storage/samples.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "server/core/status_macros.h"
#include "storage/internal/context.h"
#include "storage/internal/sample_key.h"

namespace uwb::storage {
namespace {

using internal::Connection;
using internal::Statement;

// id -> key tables are small (one row per device ever seen): read whole, index = key.
absl::StatusOr<std::vector<std::string>> KeyTable(Connection& db, const std::string& sql) {
  UWB_ASSIGN_OR_RETURN(Statement * stmt, db.Prepare(sql));
  std::vector<std::string> ids(1);  // keys start at 1
  for (;;) {
    UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read key table"));
    if (!row) break;
    const int64_t key = stmt->Int(0);
    if (key <= 0 || key > (int64_t{1} << 24)) {
      return absl::DataLossError(absl::StrCat("key table holds an implausible key ", key));
    }
    if (static_cast<size_t>(key) >= ids.size()) ids.resize(static_cast<size_t>(key) + 1);
    ids[static_cast<size_t>(key)] = stmt->Text(1);
  }
  return ids;
}

uint64_t PairKey(int64_t a, int64_t b) {
  if (a > b) std::swap(a, b);
  return (static_cast<uint64_t>(a) << 32) | static_cast<uint64_t>(b);
}

}  // namespace

absl::StatusOr<int64_t> SampleReader::ForEachSample(const SampleQuery& query,
                                                    const SampleChunkCallback& callback) {
  if (query.chunk_size <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("sample query chunk_size = ", query.chunk_size,
                                                   " is not accepted; expected > 0"));
  }
  if (query.from_ns >= query.to_ns) return 0;
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<int64_t> {
        UWB_ASSIGN_OR_RETURN(std::vector<std::string> devices,
                             KeyTable(db, "SELECT key, id FROM device_keys"));
        UWB_ASSIGN_OR_RETURN(std::vector<std::string> gateways,
                             KeyTable(db, "SELECT key, id FROM gateways"));
        absl::flat_hash_map<std::string, int64_t> key_of;
        for (size_t k = 1; k < devices.size(); ++k) {
          if (!devices[k].empty()) key_of[devices[k]] = static_cast<int64_t>(k);
        }
        // Filters on integer keys, applied while scanning: a byte per device, a hash per pair.
        std::vector<char> device_ok;
        if (!query.devices.empty()) {
          device_ok.assign(devices.size(), 0);
          for (const std::string& id : query.devices) {
            if (auto it = key_of.find(id); it != key_of.end()) device_ok[it->second] = 1;
          }
          if (std::find(device_ok.begin(), device_ok.end(), 1) == device_ok.end()) {
            return int64_t{0};  // none of the devices has ever ranged
          }
        }
        absl::flat_hash_set<uint64_t> pair_ok;
        for (const auto& [a, b] : query.pairs) {
          auto ia = key_of.find(a), ib = key_of.find(b);
          if (ia != key_of.end() && ib != key_of.end()) {
            pair_ok.insert(PairKey(ia->second, ib->second));
          }
        }
        if (!query.pairs.empty() && pair_ok.empty()) return int64_t{0};

        const bool windowed = query.from_ns != std::numeric_limits<int64_t>::min() ||
                              query.to_ns != std::numeric_limits<int64_t>::max();
        std::string sql =
            "SELECT id, initiator, responder, gateway, seq, time_ns, ads_tof_ticks, rx_power_dbm";
        if (query.include_timestamps) {
          sql += ", poll_tx, poll_rx, resp_tx, resp_rx, final_tx, final_rx";
        }
        // Without a window a table scan in rowid order beats walking the time index.
        sql += windowed ? " FROM samples WHERE time_ns >= ?1 AND time_ns < ?2 ORDER BY time_ns"
                        : " FROM samples";
        UWB_ASSIGN_OR_RETURN(Statement * stmt, db.Prepare(sql));
        if (windowed) {
          stmt->Bind(1, query.from_ns);
          stmt->Bind(2, query.to_ns);
        }
        sqlite3_stmt* s = stmt->get();
        std::vector<StoredSample> chunk;
        chunk.reserve(static_cast<size_t>(query.chunk_size));
        const SampleChunk view_base{{}, &devices, &gateways};
        int64_t delivered = 0;
        auto flush = [&]() -> absl::Status {
          SampleChunk view = view_base;
          view.samples = absl::MakeConstSpan(chunk);
          absl::Status status = callback(view);
          delivered += static_cast<int64_t>(chunk.size());
          chunk.clear();
          return status;
        };
        const int64_t max_key = static_cast<int64_t>(devices.size()) - 1;
        for (;;) {
          const int rc = sqlite3_step(s);
          if (rc == SQLITE_DONE) break;
          if (rc != SQLITE_ROW) {
            absl::Status status = internal::SqliteStatus(db.get(), rc, "scan samples");
            stmt->Reset();
            return status;
          }
          const int64_t initiator = sqlite3_column_int64(s, 1);
          const int64_t responder = sqlite3_column_int64(s, 2);
          if (initiator <= 0 || initiator > max_key || responder <= 0 || responder > max_key) {
            stmt->Reset();
            return absl::DataLossError(absl::StrCat("sample row ", sqlite3_column_int64(s, 0),
                                                    " refers to an unknown device key"));
          }
          if (!device_ok.empty() && (!device_ok[initiator] || !device_ok[responder])) continue;
          if (!pair_ok.empty() && !pair_ok.contains(PairKey(initiator, responder))) continue;
          StoredSample& out = chunk.emplace_back();
          out.row_id = sqlite3_column_int64(s, 0);
          out.initiator = static_cast<DeviceKey>(initiator);
          out.responder = static_cast<DeviceKey>(responder);
          out.gateway = static_cast<GatewayKey>(sqlite3_column_int64(s, 3));
          // NULL (before schema v4) or derived by the store: the gateway sent none.
          out.seq = sqlite3_column_type(s, 4) == SQLITE_NULL ||
                            internal::IsDerivedSeq(sqlite3_column_int64(s, 4))
                        ? -1
                        : sqlite3_column_int64(s, 4);
          out.time_ns = sqlite3_column_int64(s, 5);
          out.ads_tof_ticks = sqlite3_column_double(s, 6);
          if (sqlite3_column_type(s, 7) != SQLITE_NULL) {
            out.rx_power_dbm = sqlite3_column_double(s, 7);
          }
          if (query.include_timestamps) {
            out.timestamps.poll_tx = static_cast<uint64_t>(sqlite3_column_int64(s, 8));
            out.timestamps.poll_rx = static_cast<uint64_t>(sqlite3_column_int64(s, 9));
            out.timestamps.resp_tx = static_cast<uint64_t>(sqlite3_column_int64(s, 10));
            out.timestamps.resp_rx = static_cast<uint64_t>(sqlite3_column_int64(s, 11));
            out.timestamps.final_tx = static_cast<uint64_t>(sqlite3_column_int64(s, 12));
            out.timestamps.final_rx = static_cast<uint64_t>(sqlite3_column_int64(s, 13));
          }
          if (static_cast<int64_t>(chunk.size()) == query.chunk_size) {
            if (absl::Status status = flush(); !status.ok()) {
              stmt->Reset();
              return status;
            }
          }
        }
        stmt->Reset();
        if (!chunk.empty()) UWB_RETURN_IF_ERROR(flush());
        return delivered;
      });
}

absl::StatusOr<std::vector<RangingSample>> SampleReader::ReadSamples(SampleQuery query) {
  query.include_timestamps = true;
  std::vector<RangingSample> samples;
  UWB_RETURN_IF_ERROR(ForEachSample(query, [&](const SampleChunk& chunk) {
                        for (const StoredSample& s : chunk.samples) {
                          samples.push_back(ToRangingSample(s, chunk));
                        }
                        return absl::OkStatus();
                      }).status());
  return samples;
}

absl::StatusOr<int64_t> SampleReader::CountSamples() {
  return internal::WithReadSnapshot(*context_->readers, [](Connection& db) {
    return db.QueryInt("SELECT count(*) FROM samples");
  });
}

absl::StatusOr<std::vector<std::string>> SampleReader::DeviceKeyTable() {
  return internal::WithReadSnapshot(*context_->readers, [](Connection& db) {
    return KeyTable(db, "SELECT key, id FROM device_keys");
  });
}

absl::StatusOr<std::vector<std::string>> SampleReader::GatewayKeyTable() {
  return internal::WithReadSnapshot(*context_->readers, [](Connection& db) {
    return KeyTable(db, "SELECT key, id FROM gateways");
  });
}

RangingSample ToRangingSample(const StoredSample& s, const SampleChunk& chunk) {
  auto name = [](const std::vector<std::string>* table, int32_t key) {
    return table != nullptr && key > 0 && static_cast<size_t>(key) < table->size()
               ? (*table)[static_cast<size_t>(key)]
               : std::string();
  };
  RangingSample out;
  out.initiator = name(chunk.device_ids, s.initiator);
  out.responder = name(chunk.device_ids, s.responder);
  out.timestamps = s.timestamps;
  out.time_ns = s.time_ns;
  out.gateway = name(chunk.gateway_ids, s.gateway);
  if (s.seq >= 0) out.seq = static_cast<uint64_t>(s.seq);
  if (!std::isnan(s.rx_power_dbm)) out.rx_power_dbm = s.rx_power_dbm;
  return out;
}

}  // namespace uwb::storage
