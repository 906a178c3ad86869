// Storage benchmark: ingest throughput through the Store against a bare sqlite3 prepared-
// statement loop inserting the same rows into the same schema, in transactions of the size the
// store's group commit actually used, measured in the same run (the loop is the limit: the
// store cannot write faster than SQLite itself). Then the calibration scan's read rate against
// a bare SELECT loop over the same columns. Prints a table of rates and ratios.
//
//   storage_bench [--samples N] [--batch B] [--gateways G] [--dir PATH] [--reps R]
#include <sqlite3.h>
#include <stdlib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/sim/scenario.h"
#include "storage/internal/sample_insert.h"
#include "storage/internal/sample_key.h"
#include "storage/internal/schema.h"
#include "storage/store.h"

namespace uwb::storage {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

void Check(bool ok, const std::string& what) {
  if (!ok) {
    std::fprintf(stderr, "storage_bench: %s\n", what.c_str());
    std::exit(1);
  }
}

void CheckStatus(const absl::Status& status, const std::string& what) {
  Check(status.ok(), absl::StrCat(what, ": ", status.message()));
}

struct Config {
  int64_t samples = 1'000'000;
  int64_t batch = 1000;
  int gateways = 2;
  int reps = 3;
  std::string dir;
};

// The gateway streams: gateway g gets every G-th batch of the simulated log, renumbered per
// gateway so (gateway, seq) stays unique.
std::vector<std::vector<IngestBatch>> MakeStreams(const Config& config) {
  sim::JigParams jig;
  jig.devices = 8;
  jig.samples_per_pair = static_cast<int>(config.samples / 28 + 1);  // at least 28 pairs
  sim::Simulation simulation = sim::SimulateJig(jig, {}, {}, 1);
  Check(simulation.samples.size() >= static_cast<size_t>(config.samples), "simulated too few");
  simulation.samples.resize(static_cast<size_t>(config.samples));
  std::vector<std::vector<IngestBatch>> streams(static_cast<size_t>(config.gateways));
  std::vector<uint64_t> seq(streams.size(), 0);
  for (size_t start = 0, b = 0; start < simulation.samples.size();
       start += static_cast<size_t>(config.batch), ++b) {
    const size_t g = b % streams.size();
    IngestBatch batch;
    batch.gateway = absl::StrCat("gw-", g);
    const size_t end =
        std::min(simulation.samples.size(), start + static_cast<size_t>(config.batch));
    for (size_t k = start; k < end; ++k) {
      RangingSample s = simulation.samples[k];
      s.gateway = batch.gateway;
      s.seq = ++seq[g];
      batch.samples.push_back(std::move(s));
    }
    streams[g].push_back(std::move(batch));
  }
  return streams;
}

void RemoveDb(const std::string& path) {
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path + suffix);
}

struct StoreRun {
  double seconds = 0;
  int64_t samples = 0;
  int64_t transactions = 0;
};

StoreRun RunStore(const std::string& path, Durability durability,
                  const std::vector<std::vector<IngestBatch>>& streams) {
  RemoveDb(path);
  StoreOptions options;
  options.path = path;
  options.durability = durability;
  auto store = Store::Open(options);
  CheckStatus(store.status(), "open store");
  std::atomic<int64_t> inserted{0}, failed{0};
  const Clock::time_point start = Clock::now();
  std::vector<std::thread> gateways;
  for (const auto& stream : streams) {
    gateways.emplace_back([&] {
      for (const IngestBatch& batch : stream) {
        // A copy per submission, as a server handler owns the batch it decoded.
        CheckStatus((*store)->Submit(batch,
                                     [&](absl::StatusOr<IngestResult> r) {
                                       if (r.ok()) {
                                         inserted += r->inserted;
                                       } else {
                                         ++failed;
                                       }
                                     }),
                    "submit");
      }
    });
  }
  for (auto& t : gateways) t.join();
  CheckStatus((*store)->Flush(), "flush");
  const Clock::time_point end = Clock::now();
  Check(failed == 0, "a batch failed");
  StoreRun run{Seconds(start, end), inserted.load(), (*store)->stats().transactions};
  return run;
}

// The limit: rows fully prepared in memory (keys resolved, ToF computed), one prepared INSERT,
// BEGIN/COMMIT every `per_transaction` rows, same schema and pragmas as the store's writer.
struct Row {
  int64_t gateway, seq, initiator, responder, time_ns;
  int64_t t[6];
  double tof, rx_power_dbm;
  int64_t content_hash;
};

double RunBareLoop(const std::string& path, Durability durability, const std::vector<Row>& rows,
                   int64_t devices, int64_t gateways, int64_t per_transaction) {
  RemoveDb(path);
  auto db = internal::Connection::Open(path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, 10000);
  CheckStatus(db.status(), "open bare db");
  internal::Connection& c = **db;
  CheckStatus(
      c.Exec(absl::StrCat("PRAGMA journal_mode = WAL; PRAGMA synchronous = ",
                          durability == Durability::kFull ? "FULL" : "NORMAL",
                          "; PRAGMA cache_size = -65536; PRAGMA journal_size_limit = 67108864")),
      "pragmas");
  CheckStatus(internal::Migrate(c), "schema");
  std::string keys = "BEGIN;";
  for (int64_t k = 1; k <= devices; ++k) {
    absl::StrAppend(&keys, "INSERT INTO device_keys (key, id) VALUES (", k, ", 'd", k, "');");
  }
  for (int64_t k = 1; k <= gateways; ++k) {
    absl::StrAppend(&keys, "INSERT INTO gateways (key, id, created_ns) VALUES (", k, ", 'g", k,
                    "', 0);");
  }
  CheckStatus(c.Exec(keys + "COMMIT"), "keys");
  sqlite3_stmt* insert = nullptr;
  Check(sqlite3_prepare_v3(c.get(), internal::kInsertSampleSql, -1, SQLITE_PREPARE_PERSISTENT,
                           &insert, nullptr) == SQLITE_OK,
        "prepare");
  sqlite3_stmt* begin = nullptr;
  sqlite3_stmt* commit = nullptr;
  sqlite3_prepare_v2(c.get(), "BEGIN IMMEDIATE", -1, &begin, nullptr);
  sqlite3_prepare_v2(c.get(), "COMMIT", -1, &commit, nullptr);
  const Clock::time_point start = Clock::now();
  for (size_t k = 0; k < rows.size(); ++k) {
    if (k % static_cast<size_t>(per_transaction) == 0) {
      if (k > 0) {
        Check(sqlite3_step(commit) == SQLITE_DONE, "commit");
        sqlite3_reset(commit);
      }
      Check(sqlite3_step(begin) == SQLITE_DONE, "begin");
      sqlite3_reset(begin);
    }
    const Row& r = rows[k];
    sqlite3_bind_int64(insert, 1, r.gateway);
    sqlite3_bind_int64(insert, 2, r.seq);
    sqlite3_bind_int64(insert, 3, r.initiator);
    sqlite3_bind_int64(insert, 4, r.responder);
    sqlite3_bind_int64(insert, 5, r.time_ns);
    for (int j = 0; j < 6; ++j) sqlite3_bind_int64(insert, 6 + j, r.t[j]);
    sqlite3_bind_double(insert, 12, r.tof);
    sqlite3_bind_double(insert, 13, r.rx_power_dbm);
    sqlite3_bind_int64(insert, 14, r.content_hash);
    Check(sqlite3_step(insert) == SQLITE_DONE, "insert");
    sqlite3_reset(insert);
  }
  Check(sqlite3_step(commit) == SQLITE_DONE, "final commit");
  const Clock::time_point end = Clock::now();
  sqlite3_finalize(insert);
  sqlite3_finalize(begin);
  sqlite3_finalize(commit);
  return Seconds(start, end);
}

std::vector<Row> PrepareRows(const std::vector<std::vector<IngestBatch>>& streams,
                             int64_t* devices) {
  std::map<std::string, int64_t> device_keys;
  std::vector<Row> rows;
  // Same interleaving of gateways as the store sees (approximately: round-robin batches).
  size_t max_batches = 0;
  for (const auto& s : streams) max_batches = std::max(max_batches, s.size());
  for (size_t b = 0; b < max_batches; ++b) {
    for (size_t g = 0; g < streams.size(); ++g) {
      if (b >= streams[g].size()) continue;
      for (const RangingSample& s : streams[g][b].samples) {
        auto key = [&](const std::string& id) {
          return device_keys.emplace(id, static_cast<int64_t>(device_keys.size()) + 1)
              .first->second;
        };
        const DsTwrTimestamps& t = s.timestamps;
        const int64_t initiator = key(s.initiator), responder = key(s.responder);
        rows.push_back({static_cast<int64_t>(g) + 1,
                        static_cast<int64_t>(*s.seq),
                        initiator,
                        responder,
                        *s.time_ns,
                        {static_cast<int64_t>(t.poll_tx), static_cast<int64_t>(t.poll_rx),
                         static_cast<int64_t>(t.resp_tx), static_cast<int64_t>(t.resp_rx),
                         static_cast<int64_t>(t.final_tx), static_cast<int64_t>(t.final_rx)},
                        AdsTofTicks(ComputeIntervals(t)),
                        s.rx_power_dbm.value_or(0),
                        internal::ContentHash(static_cast<int32_t>(initiator),
                                              static_cast<int32_t>(responder), t)});
      }
    }
  }
  *devices = static_cast<int64_t>(device_keys.size());
  return rows;
}

// Bare read loop: the same columns the calibration scan reads, summed so nothing is skipped.
// The connection is kept across repetitions, as the store's pooled readers are.
double BareReadSeconds(internal::Connection& db, int64_t* rows) {
  sqlite3_stmt* stmt = nullptr;
  sqlite3_prepare_v2(db.get(),
                     "SELECT id, initiator, responder, gateway, seq, time_ns, ads_tof_ticks, "
                     "rx_power_dbm FROM samples",
                     -1, &stmt, nullptr);
  const Clock::time_point start = Clock::now();
  double sum = 0;
  int64_t n = 0;
  while (sqlite3_step(stmt) == SQLITE_ROW) {
    // Every column the scan delivers, as it decodes them, so both do the same SQLite work.
    int64_t ints = 0;
    for (int c = 0; c < 6; ++c) ints += sqlite3_column_int64(stmt, c);
    sum +=
        static_cast<double>(ints) + sqlite3_column_double(stmt, 6) + sqlite3_column_double(stmt, 7);
    ++n;
  }
  const Clock::time_point end = Clock::now();
  sqlite3_finalize(stmt);
  Check(sum != 0, "empty scan");
  *rows = n;
  return Seconds(start, end);
}

double ScanSeconds(Store& store, const SampleQuery& query, int64_t* rows) {
  double sum = 0;
  const Clock::time_point start = Clock::now();
  auto n = store.samples().ForEachSample(query, [&](const SampleChunk& chunk) {
    for (const StoredSample& s : chunk.samples) sum += s.ads_tof_ticks;
    return absl::OkStatus();
  });
  const Clock::time_point end = Clock::now();
  CheckStatus(n.status(), "scan");
  Check(sum != 0 || *n == 0, "scan sum");
  *rows = *n;
  return Seconds(start, end);
}

int Main(int argc, char** argv) {
  Config config;
  for (int k = 1; k + 1 < argc; k += 2) {
    const std::string flag = argv[k];
    const char* value = argv[k + 1];
    if (flag == "--samples") {
      config.samples = std::atoll(value);
    } else if (flag == "--batch") {
      config.batch = std::atoll(value);
    } else if (flag == "--gateways") {
      config.gateways = std::atoi(value);
    } else if (flag == "--reps") {
      config.reps = std::atoi(value);
    } else if (flag == "--dir") {
      config.dir = value;
    } else {
      Check(false, absl::StrCat("unknown flag '", flag,
                                "'; expected --samples, --batch, --gateways, --reps, --dir"));
    }
  }
  Check(config.samples > 0 && config.batch > 0 && config.gateways > 0 && config.reps > 0,
        "--samples, --batch, --gateways and --reps must be > 0");
  if (config.dir.empty()) {
    std::string pattern =
        (std::filesystem::temp_directory_path() / "uwb_storage_bench_XXXXXX").string();
    Check(mkdtemp(pattern.data()) != nullptr, "mkdtemp");
    config.dir = pattern;
  }
  std::filesystem::create_directories(config.dir);
  const std::string store_path = config.dir + "/store.db";
  const std::string bare_path = config.dir + "/bare.db";

  std::printf(
      "generating %lld simulated jig samples (8 devices), %lld-sample batches from %d "
      "gateway threads; files in %s\n",
      static_cast<long long>(config.samples), static_cast<long long>(config.batch), config.gateways,
      config.dir.c_str());
  const auto streams = MakeStreams(config);
  int64_t devices = 0;
  const std::vector<Row> rows = PrepareRows(streams, &devices);

  std::printf("\n%-8s %14s %14s %8s %10s %8s\n", "sync", "store (/s)", "bare loop (/s)", "ratio",
              "txn size", "target");
  for (Durability durability : {Durability::kNormal, Durability::kFull}) {
    double best_store = 0, best_bare = 0;
    int64_t txn_size = 0;
    // Interleaved repetitions, best of each: the machine is shared, noise only slows things.
    for (int rep = 0; rep < config.reps; ++rep) {
      const StoreRun run = RunStore(store_path, durability, streams);
      Check(run.samples == config.samples, "store did not insert every sample");
      txn_size = std::max<int64_t>(1, run.samples / std::max<int64_t>(1, run.transactions));
      const double bare =
          RunBareLoop(bare_path, durability, rows, devices, config.gateways, txn_size);
      best_store = std::max(best_store, static_cast<double>(run.samples) / run.seconds);
      best_bare = std::max(best_bare, static_cast<double>(rows.size()) / bare);
    }
    const bool normal = durability == Durability::kNormal;
    std::printf(
        "%-8s %14.0f %14.0f %7.2fx %10lld %8s\n", normal ? "NORMAL" : "FULL", best_store, best_bare,
        best_store / best_bare, static_cast<long long>(txn_size),
        normal ? (best_store >= 300e3 && best_store / best_bare >= 0.7 ? "met" : "MISSED") : "-");
  }

  // Read rates on the last store file (FULL; same rows either way).
  auto store = Store::Open([&] {
    StoreOptions o;
    o.path = store_path;
    return o;
  }());
  CheckStatus(store.status(), "reopen for reads");
  auto bare_db = internal::Connection::Open(store_path, SQLITE_OPEN_READONLY, 10000);
  CheckStatus(bare_db.status(), "open bare reader");
  CheckStatus((*bare_db)->Exec("PRAGMA mmap_size = 1073741824"), "mmap");
  int64_t bare_rows = 0;
  double bare_read = 1e9;
  double scan_all = 1e9, scan_window = 1e9, scan_devices = 1e9;
  int64_t n_all = 0, n_window = 0, n_devices = 0;
  SampleQuery window;
  window.from_ns = 0;  // whole range through the time index
  SampleQuery some;
  some.devices = {streams[0][0].samples[0].initiator, streams[0][0].samples[0].responder};
  for (int rep = 0; rep < config.reps; ++rep) {
    bare_read = std::min(bare_read, BareReadSeconds(**bare_db, &bare_rows));
    scan_all = std::min(scan_all, ScanSeconds(**store, {}, &n_all));
    scan_window = std::min(scan_window, ScanSeconds(**store, window, &n_window));
    scan_devices = std::min(scan_devices, ScanSeconds(**store, some, &n_devices));
  }
  std::printf("\n%-34s %10s %14s %8s\n", "calibration read", "samples", "rate (/s)", "ratio");
  std::printf("%-34s %10lld %14.0f %7.2fx\n", "bare SELECT loop (baseline)",
              static_cast<long long>(bare_rows), bare_rows / bare_read, 1.0);
  std::printf("%-34s %10lld %14.0f %7.2fx\n", "ForEachSample, all", static_cast<long long>(n_all),
              n_all / scan_all, (n_all / scan_all) / (bare_rows / bare_read));
  std::printf("%-34s %10lld %14.0f %7.2fx\n", "ForEachSample, time window (index)",
              static_cast<long long>(n_window), n_window / scan_window,
              (n_window / scan_window) / (bare_rows / bare_read));
  std::printf("%-34s %10lld %14.0f %7s\n", "ForEachSample, 2 devices of 8",
              static_cast<long long>(n_devices), n_devices / scan_devices, "-");
  std::printf("  (rows scanned per second for the device filter: %.0f)\n",
              bare_rows / scan_devices);
  store->reset();
  bare_db->reset();
  RemoveDb(store_path);
  RemoveDb(bare_path);
  return 0;
}

}  // namespace
}  // namespace uwb::storage

int main(int argc, char** argv) { return uwb::storage::Main(argc, argv); }
