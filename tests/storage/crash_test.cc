// Crash consistency: a child process ingests batches and reports each one on a pipe from the
// commit callback; the parent SIGKILLs it mid-stream, reopens the file, and checks that every
// reported batch is stored whole, no batch is stored in part, and integrity_check is ok.
// Several rounds reuse the same file, so recovery of a crashed WAL is exercised too.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/storage/test_util.h"

namespace uwb::storage {
namespace {

using test::MakeSamples;
using test::RawDb;
using test::TempDir;

constexpr int kBatchSamples = 100;

// Runs in the child: never returns.
[[noreturn]] void IngestForever(const StoreOptions& options, int fd, uint64_t first_batch) {
  auto store = Store::Open(options);
  if (!store.ok()) {
    std::fprintf(stderr, "child: %s\n", std::string(store.status().message()).c_str());
    _exit(2);
  }
  for (uint64_t b = first_batch;; ++b) {
    IngestBatch batch{"gw-crash",
                      MakeSamples({"A0", "A1", "A2", "T0"}, kBatchSamples, b * kBatchSamples)};
    absl::Status queued = (*store)->Submit(std::move(batch), [fd, b](auto result) {
      if (!result.ok()) return;
      const std::string line = absl::StrCat(b, "\n");
      // One write() under PIPE_BUF bytes is atomic: a line is either whole or absent.
      if (write(fd, line.data(), line.size()) < 0) _exit(3);
    });
    if (!queued.ok()) _exit(4);
  }
}

// Reads acknowledged batch numbers until `kill_after` arrived, kills the child, then drains the
// pipe to EOF (acks written just before the kill still count).
std::set<uint64_t> AcknowledgedUntilKilled(pid_t child, int fd, size_t kill_after) {
  std::set<uint64_t> acked;
  std::string buffer;
  bool killed = false;
  char chunk[4096];
  for (;;) {
    const ssize_t n = read(fd, chunk, sizeof(chunk));
    if (n <= 0) break;
    buffer.append(chunk, static_cast<size_t>(n));
    size_t end;
    while ((end = buffer.find('\n')) != std::string::npos) {
      uint64_t b = 0;
      EXPECT_TRUE(absl::SimpleAtoi(buffer.substr(0, end), &b)) << buffer.substr(0, end);
      acked.insert(b);
      buffer.erase(0, end + 1);
    }
    if (!killed && acked.size() >= kill_after) {
      kill(child, SIGKILL);
      killed = true;
    }
  }
  if (!killed) kill(child, SIGKILL);
  int status = 0;
  waitpid(child, &status, 0);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
      << "child ended on its own (status " << status << ") before the kill";
  return acked;
}

void RunCrashRounds(Durability durability) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("uwb.db");
  options.durability = durability;
  options.queue_capacity_samples = 20 * kBatchSamples;
  std::set<uint64_t> all_acked;
  for (uint64_t round = 0; round < 3; ++round) {
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    const uint64_t first_batch = round * 1'000'000;
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      close(fds[0]);
      IngestForever(options, fds[1], first_batch);
    }
    close(fds[1]);
    std::set<uint64_t> acked = AcknowledgedUntilKilled(child, fds[0], 40 + 20 * round);
    close(fds[0]);
    ASSERT_GE(acked.size(), 40u) << "round " << round;
    all_acked.insert(acked.begin(), acked.end());

    // Reopen through the store (recovers the WAL), then count each batch's rows.
    auto store = Store::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    std::map<uint64_t, int> rows_per_batch;
    ASSERT_TRUE(
        (*store)
            ->samples()
            .ForEachSample({},
                           [&](const SampleChunk& chunk) {
                             for (const StoredSample& s : chunk.samples) {
                               ++rows_per_batch[static_cast<uint64_t>(s.seq) / kBatchSamples];
                             }
                             return absl::OkStatus();
                           })
            .ok());
    for (uint64_t b : all_acked) {
      EXPECT_EQ(rows_per_batch[b], kBatchSamples) << "acknowledged batch " << b << " lost";
    }
    for (const auto& [b, rows] : rows_per_batch) {
      EXPECT_EQ(rows, kBatchSamples) << "batch " << b << " stored in part";
    }
    store->reset();
    RawDb raw(options.path);
    EXPECT_EQ(raw.Query("PRAGMA integrity_check"), "ok");
  }
}

TEST(StorageCrashTest, SigkilledWriterKeepsEveryAcknowledgedBatchNormal) {
  RunCrashRounds(Durability::kNormal);
}

TEST(StorageCrashTest, SigkilledWriterKeepsEveryAcknowledgedBatchFull) {
  RunCrashRounds(Durability::kFull);
}

}  // namespace
}  // namespace uwb::storage
