// Schema creation and migrations on real files, and the refusal of files that are not ours:
// a refused file must be left byte-identical.
#include "storage/internal/schema.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/core/ds_twr.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::MakeSamples;
using test::OpenAt;
using test::RawDb;
using test::ReadBytes;
using test::TempDir;
using test::WriteBytes;
using ::testing::AnyOf;
using ::testing::HasSubstr;

// Opens must fail with `code` and leave the file exactly as it was.
void ExpectRefusedUnchanged(const std::string& path, absl::StatusCode code,
                            const std::string& message_part) {
  const std::string before = ReadBytes(path);
  auto store = OpenAt(path);
  ASSERT_FALSE(store.ok()) << "opened a file it should refuse";
  EXPECT_EQ(store.status().code(), code) << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr(message_part));
  EXPECT_EQ(ReadBytes(path), before) << "a refused file was modified";
}

TEST(StorageSchemaTest, NewFileGetsCurrentVersionAndApplicationId) {
  TempDir dir;
  const std::string path = dir.File("uwb.db");
  ASSERT_TRUE(OpenAt(path).ok());
  RawDb raw(path, SQLITE_OPEN_READONLY);
  EXPECT_EQ(raw.Query("PRAGMA user_version"), std::to_string(internal::kSchemaVersion));
  EXPECT_EQ(raw.Query("PRAGMA application_id"), std::to_string(internal::kApplicationId));
  EXPECT_EQ(raw.Query("PRAGMA integrity_check"), "ok");
}

TEST(StorageSchemaTest, EmptyFileAndEmptySqliteDatabaseAreInitialised) {
  TempDir dir;
  const std::string empty = dir.File("empty.db");
  WriteBytes(empty, "");
  ASSERT_TRUE(OpenAt(empty).ok());
  const std::string blank = dir.File("blank.db");
  {
    RawDb raw(blank);
    raw.Exec("PRAGMA page_size = 4096; VACUUM");  // a valid database with no tables
  }
  auto store = OpenAt(blank);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->Write({"gw", MakeSamples({"A", "B"}, 5, 1)}), (IngestResult{5, 0}));
}

TEST(StorageSchemaTest, ReopeningIsIdempotent) {
  TempDir dir;
  const std::string path = dir.File("uwb.db");
  for (int k = 0; k < 3; ++k) {
    auto store = OpenAt(path);
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_EQ(*(*store)->Write({"gw", MakeSamples({"A", "B"}, 10, 1)}),
              (IngestResult{k == 0 ? 10 : 0, k == 0 ? 0 : 10}));
  }
}

// Builds `path` exactly as a version-1 binary left it, then adds rows with v1's columns: three
// device keys, a gateway, one succeeded job with one delay and `old`'s samples.
void BuildVersion1File(const std::string& path, const std::vector<RangingSample>& old) {
  auto db = internal::Connection::Open(path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, 1000);
  ASSERT_TRUE(db.ok()) << db.status();
  ASSERT_TRUE((*db)->Exec("PRAGMA journal_mode = WAL").ok());
  ASSERT_TRUE(internal::Migrate(**db, 1).ok());
  ASSERT_EQ(*(*db)->QueryInt("PRAGMA user_version"), 1);
  ASSERT_TRUE((*db)
                  ->Exec("INSERT INTO device_keys (key, id) VALUES (1, 'A0'), (2, 'A1'), "
                         "(3, 'T0'); INSERT INTO gateways (key, id, created_ns) VALUES "
                         "(1, 'gw-1', 5); INSERT INTO calibration_jobs (id, method, parameters, "
                         "status, created_ns) VALUES (1, 'paper', '{}', 'succeeded', 7); "
                         "INSERT INTO calibration_delays VALUES (1, 'A0', 32870.5, 0.4)")
                  .ok());
  for (const RangingSample& s : old) {
    const int64_t a = s.initiator == "A0" ? 1 : s.initiator == "A1" ? 2 : 3;
    const int64_t b = s.responder == "A0" ? 1 : s.responder == "A1" ? 2 : 3;
    const DsTwrTimestamps& t = s.timestamps;
    ASSERT_TRUE((*db)
                    ->Exec(absl::StrCat("INSERT INTO samples (gateway, seq, initiator, "
                                        "responder, time_ns, poll_tx, poll_rx, resp_tx, "
                                        "resp_rx, final_tx, final_rx, rx_power_dbm) VALUES (1, ",
                                        *s.seq, ", ", a, ", ", b, ", ", *s.time_ns, ", ", t.poll_tx,
                                        ", ", t.poll_rx, ", ", t.resp_tx, ", ", t.resp_rx, ", ",
                                        t.final_tx, ", ", t.final_rx, ", ", *s.rx_power_dbm, ")"))
                    .ok());
  }
}

// Version 4 dedupes on (gateway, seq, content). Rows of older versions — gateway seqs, seqs the
// server used to derive from a hash (bit 62 set), NULL seqs — keep deduplicating after it.
TEST(StorageSchemaTest, UpgradeToVersion4KeepsEveryOldRowDeduplicating) {
  TempDir dir;
  const std::string path = dir.File("v1.db");
  const std::vector<RangingSample> old = MakeSamples({"A0", "A1", "T0"}, 10, 1);
  BuildVersion1File(path, old);
  if (HasFatalFailure()) return;
  // Two seq-less exchanges as older servers stored them.
  const RangingSample hashed = test::MakeSample("A0", "T0", 5, std::nullopt, "gw-1", 501);
  const RangingSample null_seq = test::MakeSample("A1", "T0", 6, std::nullopt, "gw-1", 502);
  {
    RawDb raw(path);
    for (const auto& [sample, seq] : {std::pair{&hashed, std::string("4611686018427400000")},
                                      std::pair{&null_seq, std::string("NULL")}}) {
      const DsTwrTimestamps& t = sample->timestamps;
      raw.Exec(absl::StrCat(
          "INSERT INTO samples (gateway, seq, initiator, responder, time_ns, poll_tx, poll_rx, "
          "resp_tx, resp_rx, final_tx, final_rx) VALUES (1, ",
          seq, ", ", sample->initiator == "A0" ? 1 : 2, ", 3, ", *sample->time_ns, ", ", t.poll_tx,
          ", ", t.poll_rx, ", ", t.resp_tx, ", ", t.resp_rx, ", ", t.final_tx, ", ", t.final_rx,
          ")"));
    }
  }
  auto store = OpenAt(path);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->samples().CountSamples(), 12);
  {
    RawDb raw(path, SQLITE_OPEN_READONLY);
    EXPECT_EQ(raw.Query("SELECT count(*) FROM samples WHERE seq IS NULL OR content_hash = 0"), "0");
    EXPECT_EQ(raw.Query("PRAGMA integrity_check"), "ok");
  }
  // The same exchanges again — with their seqs, and the two seq-less ones without — are all
  // duplicates; seq 3 with other content is a restarted gateway: stored and counted.
  std::vector<RangingSample> again = old;
  again.push_back(hashed);
  again.push_back(null_seq);
  EXPECT_EQ(*(*store)->Write({"gw-1", again}), (IngestResult{0, 12, 0}));
  EXPECT_EQ(*(*store)->Write({"gw-1", {test::MakeSample("A0", "A1", 7, 3, "", 999)}}),
            (IngestResult{1, 0, 1}));
}

TEST(StorageSchemaTest, UpgradesARealVersion1File) {
  TempDir dir;
  const std::string path = dir.File("v1.db");
  const std::vector<RangingSample> old = MakeSamples({"A0", "A1", "T0"}, 30, 1);
  BuildVersion1File(path, old);
  if (HasFatalFailure()) return;
  auto store = OpenAt(path);
  ASSERT_TRUE(store.ok()) << store.status();
  {
    RawDb raw(path, SQLITE_OPEN_READONLY);
    EXPECT_EQ(raw.Query("PRAGMA user_version"), std::to_string(internal::kSchemaVersion));
    EXPECT_EQ(raw.Query("SELECT count(*) FROM samples WHERE ads_tof_ticks IS NULL"), "0");
  }
  // The back-filled ToF equals what the writer stores for new rows.
  int64_t checked = 0;
  SampleQuery with_timestamps;
  with_timestamps.include_timestamps = true;
  ASSERT_TRUE((*store)
                  ->samples()
                  .ForEachSample(with_timestamps,
                                 [&](const SampleChunk& chunk) {
                                   for (const StoredSample& s : chunk.samples) {
                                     const double expected =
                                         AdsTofTicks(ComputeIntervals(s.timestamps));
                                     EXPECT_NEAR(s.ads_tof_ticks, expected, 1e-9);
                                     ++checked;
                                   }
                                   return absl::OkStatus();
                                 })
                  .ok());
  EXPECT_EQ(checked, 30);
  auto read = (*store)->samples().ReadSamples({});
  ASSERT_TRUE(read.ok());
  for (size_t k = 0; k < old.size(); ++k) {
    RangingSample expected = old[k];
    expected.gateway = "gw-1";
    EXPECT_EQ((*read)[k], expected) << "sample " << k;
  }
  // Old rows still deduplicate new submissions, and old results read with what they lack (v5's
  // verdict, v9's counts and robust pair statistics) as not known.
  EXPECT_EQ(*(*store)->Write({"gw-1", MakeSamples({"A0", "A1", "T0"}, 40, 1)}),
            (IngestResult{10, 30}));
  auto result = (*store)->calibrations().GetResult(1);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->method, calibration::Method::kPaper);
  ASSERT_EQ(result->devices.size(), 1u);
  EXPECT_EQ(result->devices[0].delay_ticks, 32870.5);
  EXPECT_EQ(result->devices[0].stderr_ticks, 0.4);  // carried through the v3 rebuild
  EXPECT_EQ(result->verdict.level, calibration::VerdictLevel::kNotAssessed);
  EXPECT_TRUE(result->excluded_pairs.empty());
  EXPECT_EQ(result->samples_used, 0);
}

// Version 7 adds the zone tables to a version-6 file: its positions stay readable and zones,
// events and occupancy work on it at once.
// Version 7 added zones, 8 the tracking filter's columns: a fix stored before has none.
TEST(StorageSchemaTest, UpgradeFromVersion6AddsZonesAndTrackedColumnsAndKeepsPositions) {
  TempDir dir;
  const std::string path = dir.File("v6.db");
  {
    auto db = internal::Connection::Open(path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, 1000);
    ASSERT_TRUE(db.ok()) << db.status();
    ASSERT_TRUE((*db)->Exec("PRAGMA journal_mode = WAL").ok());
    ASSERT_TRUE(internal::Migrate(**db, 6).ok());
    ASSERT_TRUE((*db)
                    ->Exec("INSERT INTO device_keys (key, id) VALUES (1, 'T0'); "
                           "INSERT INTO positions (tag, time_ns, x_m, y_m, z_m, anchors_used, "
                           "quality) VALUES (1, 42, 1.5, 2.5, 0, 4, 'good')")
                    .ok());
    RawDb raw(path, SQLITE_OPEN_READONLY);
    EXPECT_EQ(raw.Query("SELECT count(*) FROM sqlite_schema WHERE name LIKE 'zone%'"), "0");
  }
  auto store = OpenAt(path);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->migration_backup_path(),
            absl::StrCat(path, ".pre-v", internal::kSchemaVersion, ".bak"));
  {
    RawDb raw(path, SQLITE_OPEN_READONLY);
    EXPECT_EQ(raw.Query("PRAGMA user_version"), std::to_string(internal::kSchemaVersion));
    EXPECT_EQ(raw.Query("SELECT count(*) FROM pragma_table_info('positions') "
                        "WHERE name LIKE 'tracked_%'"),
              "11");
    EXPECT_EQ(raw.Query("SELECT group_concat(name, ',') FROM (SELECT name FROM sqlite_schema "
                        "WHERE type = 'table' AND name LIKE 'zone%' ORDER BY name)"),
              "zone_events,zone_occupancy,zone_vertices,zones");
    EXPECT_EQ(raw.Query("PRAGMA integrity_check"), "ok");
  }
  auto fix = (*store)->positions().Latest("T0");
  ASSERT_TRUE(fix.ok()) << fix.status();
  EXPECT_EQ(fix->time_ns, 42);
  EXPECT_EQ(fix->quality, "good");
  EXPECT_FALSE(fix->tracked.has_value());
  zones::Zone zone{"dock", {{0, 0}, {4, 0}, {4, 3}}, {}, {}};
  ASSERT_TRUE((*store)->zones().CreateZone(zone).ok());
  std::vector<zones::ZoneEvent> events(1);
  events[0].zone = "dock";
  events[0].tag = "T0";
  events[0].time_ns = 50;
  ASSERT_TRUE((*store)->zones().AppendEvents(events).ok());
  auto zones = (*store)->zones().ListZones();
  ASSERT_TRUE(zones.ok()) << zones.status();
  ASSERT_EQ(zones->size(), 1u);
  EXPECT_EQ((*zones)[0].zone, zone);
  EXPECT_EQ((*zones)[0].occupants, std::vector<std::string>{"T0"});
}

TEST(StorageSchemaTest, MigrationCopiesTheOldFileFirst) {
  TempDir dir;
  const std::string path = dir.File("v1.db");
  BuildVersion1File(path, MakeSamples({"A0", "A1", "T0"}, 30, 1));
  if (HasFatalFailure()) return;
  const std::string expected_backup =
      absl::StrCat(path, ".pre-v", internal::kSchemaVersion, ".bak");
  {
    auto store = OpenAt(path);
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_EQ((*store)->migration_backup_path(), expected_backup);
  }
  {
    RawDb copy(expected_backup, SQLITE_OPEN_READONLY);
    EXPECT_EQ(copy.Query("PRAGMA user_version"), "1") << "the copy is of the old schema";
    EXPECT_EQ(copy.Query("SELECT count(*) FROM samples"), "30");
    EXPECT_EQ(copy.Query("SELECT count(*) FROM calibration_jobs"), "1");
    EXPECT_EQ(copy.Query("PRAGMA integrity_check"), "ok");
  }
  const std::string first_backup = ReadBytes(expected_backup);
  {
    auto store = OpenAt(path);  // already current: nothing to copy
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_EQ((*store)->migration_backup_path(), "");
  }
  // An earlier backup (say, of a failed upgrade) is kept; the next one gets another name.
  const std::string again = dir.File("again.db");
  BuildVersion1File(again, MakeSamples({"A0", "A1", "T0"}, 5, 1));
  if (HasFatalFailure()) return;
  const std::string taken = absl::StrCat(again, ".pre-v", internal::kSchemaVersion, ".bak");
  WriteBytes(taken, "an older backup");
  auto store = OpenAt(again);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->migration_backup_path(), taken + ".2");
  EXPECT_EQ(ReadBytes(taken), "an older backup");
  EXPECT_EQ(ReadBytes(expected_backup), first_backup);
}

TEST(StorageSchemaTest, NewerSchemaIsRefusedAndUntouched) {
  TempDir dir;
  const std::string path = dir.File("uwb.db");
  ASSERT_TRUE(OpenAt(path).ok());
  {
    RawDb raw(path);
    raw.Exec("PRAGMA journal_mode = DELETE; PRAGMA user_version = 99");
  }
  ExpectRefusedUnchanged(path, absl::StatusCode::kFailedPrecondition, "schema version 99");
}

TEST(StorageSchemaTest, NewerSchemaInWalModeIsRefusedAndUntouched) {
  TempDir dir;
  const std::string path = dir.File("uwb.db");
  ASSERT_TRUE(OpenAt(path).ok());
  {
    RawDb raw(path);
    // Stays in WAL mode, as a newer binary would leave it.
    raw.Exec(absl::StrCat("PRAGMA user_version = ", internal::kSchemaVersion + 1));
  }
  ExpectRefusedUnchanged(path, absl::StatusCode::kFailedPrecondition,
                         absl::StrCat("schema version ", internal::kSchemaVersion + 1));
}

TEST(StorageSchemaTest, ForeignSqliteDatabaseIsRefusedAndUntouched) {
  TempDir dir;
  const std::string path = dir.File("other.db");
  {
    RawDb raw(path);
    raw.Exec("CREATE TABLE contacts (name TEXT); INSERT INTO contacts VALUES ('x')");
  }
  ExpectRefusedUnchanged(path, absl::StatusCode::kFailedPrecondition, "another application");
}

TEST(StorageSchemaTest, NonDatabaseFilesAreRefusedAndUntouched) {
  TempDir dir;
  const std::string text = dir.File("notes.txt");
  WriteBytes(text, "gateway,seq\nthis is a CSV, not a database\n");
  ExpectRefusedUnchanged(text, absl::StatusCode::kFailedPrecondition, "not an SQLite database");
  const std::string noise = dir.File("noise.db");
  std::string bytes(8192, '\0');
  for (size_t k = 0; k < bytes.size(); ++k) bytes[k] = static_cast<char>((k * 2654435761u) >> 13);
  WriteBytes(noise, bytes);
  ExpectRefusedUnchanged(noise, absl::StatusCode::kFailedPrecondition, "not an SQLite database");
}

TEST(StorageSchemaTest, CorruptStoreIsRefusedAndUntouched) {
  TempDir dir;
  const std::string path = dir.File("uwb.db");
  {
    auto store = OpenAt(path);
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->Write({"gw", MakeSamples({"A", "B"}, 2000, 1)}).ok());
  }  // closing checkpoints the WAL into the file
  ASSERT_FALSE(std::filesystem::exists(path + "-wal"));
  std::string bytes = ReadBytes(path);
  ASSERT_GT(bytes.size(), 8192u);
  // Keep the 100-byte file header (magic, application id, version) but wreck the schema
  // table's b-tree page that follows it.
  for (size_t k = 100; k < 4096; ++k) bytes[k] = static_cast<char>(0xA5 ^ (k & 0xff));
  WriteBytes(path, bytes);
  const std::string before = ReadBytes(path);
  auto store = OpenAt(path);
  ASSERT_FALSE(store.ok());
  EXPECT_THAT(store.status().code(),
              AnyOf(absl::StatusCode::kDataLoss, absl::StatusCode::kFailedPrecondition))
      << store.status();
  EXPECT_THAT(store.status().message(), HasSubstr("not modified"));
  EXPECT_EQ(ReadBytes(path), before);
}

TEST(StorageSchemaTest, DirectoryInPlaceOfTheFileIsRefused) {
  TempDir dir;
  const std::string path = dir.File("uwb.db");
  std::filesystem::create_directories(path);
  auto store = OpenAt(path);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
}

}  // namespace
}  // namespace uwb::storage
