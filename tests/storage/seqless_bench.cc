// Seq-less ingest against seq'd ingest: the same simulated site (20 anchors, 6 tags) repeated
// with shifted clocks until N million distinct exchanges, written through the Store twice —
// once with the gateway's seqs, once with every seq cleared (the store derives one) — each into
// a fresh database. Prints per million, for both: samples/s and bytes handed to write() per
// sample (WAL frames + checkpoints, /proc/self/io wchar); then the ratio seq-less / seq'd per
// million and overall, and each mode's last-million / first-million cost per sample (flatness).
//
//   seqless_bench [--millions M] [--batch B] [--durability full|normal] [--dir PATH]
#include <stdlib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/sim/scenario.h"
#include "server/core/dw1000_time.h"
#include "storage/store.h"

namespace uwb::storage {
namespace {

using Clock = std::chrono::steady_clock;
constexpr int64_t kMillion = 1'000'000;

void Check(bool ok, const std::string& what) {
  if (!ok) {
    std::fprintf(stderr, "seqless_bench: %s\n", what.c_str());
    std::exit(1);
  }
}

struct Config {
  int64_t millions = 10;
  int64_t batch = 500;  // what gateways send
  Durability durability = Durability::kFull;
  std::string dir;
};

// Bytes this process has passed to write()/pwrite() so far (every thread): SQLite's WAL frames
// and checkpoint copies. Unlike write_bytes it does not depend on when the kernel writes back.
int64_t WrittenBytes() {
  std::ifstream io("/proc/self/io");
  for (std::string line; std::getline(io, line);) {
    if (line.rfind("wchar:", 0) == 0) return std::stoll(line.substr(6));
  }
  return 0;
}

// One site's log; repetition r is the same exchanges r site-durations later (clocks shifted by as
// many ticks, mod 2^40), so every repetition is new data with realistic device clocks.
struct Site {
  std::vector<RangingSample> samples;
  int64_t span_ns = 0;
};

Site MakeSite() {
  sim::SiteParams params;
  params.anchors = 20;
  params.tags = 6;
  params.three_d = true;
  params.anchor_samples_min = 30;
  params.anchor_samples_max = 300;
  sim::RadioParams radio;
  radio.nlos_fraction = 0.1;
  Site site{sim::SimulateSite(params, {}, radio, 1).samples, 0};
  auto [lo, hi] = std::minmax_element(
      site.samples.begin(), site.samples.end(),
      [](const RangingSample& a, const RangingSample& b) { return *a.time_ns < *b.time_ns; });
  site.span_ns = *hi->time_ns - *lo->time_ns + 1'000'000'000;  // a second between repetitions
  return site;
}

RangingSample Shifted(const RangingSample& base, int64_t rep, int64_t span_ns) {
  RangingSample s = base;
  const uint64_t shift =
      static_cast<uint64_t>(SecondsToTicks(1e-9 * static_cast<double>(span_ns))) *
      static_cast<uint64_t>(rep);
  DsTwrTimestamps& t = s.timestamps;
  for (uint64_t* v : {&t.poll_tx, &t.poll_rx, &t.resp_tx, &t.resp_rx, &t.final_tx, &t.final_rx}) {
    *v = (*v + shift) & kTimestampMask;
  }
  *s.time_ns += rep * span_ns;
  return s;
}

struct Mark {
  Clock::time_point at;
  int64_t written = 0;
};

struct Run {
  std::vector<Mark> marks;  // marks[m]: when the m-th million was committed; marks[0] the start
  int64_t file_bytes = 0;   // db + wal at the end
};

Run Ingest(const Config& config, const Site& site, bool with_seq, const std::string& path) {
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path + suffix);
  StoreOptions options;
  options.path = path;
  options.durability = config.durability;
  auto store = Store::Open(options);
  Check(store.ok(), absl::StrCat("open: ", store.status().message()));

  const int64_t total = config.millions * kMillion;
  std::mutex mu;
  Run run;
  run.marks.push_back({Clock::now(), WrittenBytes()});
  int64_t inserted = 0;  // guarded by mu
  std::atomic<int64_t> failed{0};
  auto done = [&](absl::StatusOr<IngestResult> r) {
    if (!r.ok()) {
      ++failed;
      return;
    }
    std::lock_guard lock(mu);
    inserted += r->inserted;
    while (inserted >= static_cast<int64_t>(run.marks.size()) * kMillion) {
      run.marks.push_back({Clock::now(), WrittenBytes()});
    }
  };
  uint64_t seq = 0;
  IngestBatch batch;
  for (int64_t n = 0; n < total; ++n) {
    const size_t k = static_cast<size_t>(n % static_cast<int64_t>(site.samples.size()));
    RangingSample s =
        Shifted(site.samples[k], n / static_cast<int64_t>(site.samples.size()), site.span_ns);
    s.gateway = "gw-0";
    s.seq = with_seq ? std::optional<uint64_t>(++seq) : std::nullopt;
    batch.samples.push_back(std::move(s));
    if (static_cast<int64_t>(batch.samples.size()) == config.batch || n + 1 == total) {
      batch.gateway = "gw-0";
      Check((*store)->Submit(std::move(batch), done).ok(), "submit");
      batch = IngestBatch();
    }
  }
  Check((*store)->Flush().ok(), "flush");
  Check(failed == 0, "a batch failed");
  Check(inserted == total, absl::StrCat("inserted ", inserted, " of ", total));
  for (const char* suffix : {"", "-wal"}) {
    std::error_code ec;
    const auto size = std::filesystem::file_size(path + suffix, ec);
    if (!ec) run.file_bytes += static_cast<int64_t>(size);
  }
  return run;
}

double Rate(const Run& r, size_t m) {
  return kMillion / std::chrono::duration<double>(r.marks[m].at - r.marks[m - 1].at).count();
}
double BytesPerSample(const Run& r, size_t m) {
  return static_cast<double>(r.marks[m].written - r.marks[m - 1].written) / kMillion;
}

int Main(int argc, char** argv) {
  Config config;
  for (int k = 1; k < argc; k += 2) {
    const std::string flag = argv[k];
    Check(k + 1 < argc, absl::StrCat(flag, " needs a value"));
    const std::string value = argv[k + 1];
    if (flag == "--millions") {
      config.millions = std::atoll(value.c_str());
    } else if (flag == "--batch") {
      config.batch = std::atoll(value.c_str());
    } else if (flag == "--durability") {
      Check(value == "full" || value == "normal", "--durability is full or normal");
      config.durability = value == "full" ? Durability::kFull : Durability::kNormal;
    } else if (flag == "--dir") {
      config.dir = value;
    } else {
      Check(false, absl::StrCat("unknown flag '", flag,
                                "'; expected --millions, --batch, --durability, --dir"));
    }
  }
  Check(config.millions > 0 && config.batch > 0, "--millions and --batch must be > 0");
  if (config.dir.empty()) {
    std::string pattern =
        (std::filesystem::temp_directory_path() / "uwb_seqless_bench_XXXXXX").string();
    Check(mkdtemp(pattern.data()) != nullptr, "mkdtemp");
    config.dir = pattern;
  }
  std::filesystem::create_directories(config.dir);

  const Site site = MakeSite();
  std::printf(
      "%lld M samples: a simulated site (20 anchors, 6 tags, %zu exchanges) repeated with shifted "
      "clocks, batches of %lld, synchronous=%s; files in %s\n",
      static_cast<long long>(config.millions), site.samples.size(),
      static_cast<long long>(config.batch),
      config.durability == Durability::kFull ? "FULL" : "NORMAL", config.dir.c_str());
  const Run seqd = Ingest(config, site, /*with_seq=*/true, config.dir + "/seq.db");
  const Run seqless = Ingest(config, site, /*with_seq=*/false, config.dir + "/seqless.db");

  std::printf("\n%-8s %12s %12s %8s %14s %14s\n", "million", "seq'd (/s)", "seq-less (/s)", "ratio",
              "seq'd B/sample", "seq-less B/s.");
  for (size_t m = 1; m < seqd.marks.size(); ++m) {
    std::printf("%-8zu %12.0f %12.0f %7.2fx %14.0f %14.0f\n", m, Rate(seqd, m), Rate(seqless, m),
                Rate(seqless, m) / Rate(seqd, m), BytesPerSample(seqd, m),
                BytesPerSample(seqless, m));
  }
  auto overall = [&](const Run& r) {
    return static_cast<double>(config.millions * kMillion) /
           std::chrono::duration<double>(r.marks.back().at - r.marks.front().at).count();
  };
  auto written = [&](const Run& r) {
    return static_cast<double>(r.marks.back().written - r.marks.front().written) /
           static_cast<double>(config.millions * kMillion);
  };
  const double ratio = overall(seqless) / overall(seqd);
  std::printf("%-8s %12.0f %12.0f %7.2fx %14.0f %14.0f\n", "overall", overall(seqd),
              overall(seqless), ratio, written(seqd), written(seqless));
  std::printf("file size per sample: seq'd %.0f B, seq-less %.0f B\n",
              static_cast<double>(seqd.file_bytes) / (config.millions * kMillion),
              static_cast<double>(seqless.file_bytes) / (config.millions * kMillion));
  // Cost per sample of the last million over the first's: 1.00 is flat.
  const size_t last = seqd.marks.size() - 1;
  const double flat_seqd = Rate(seqd, 1) / Rate(seqd, last);
  const double flat_seqless = Rate(seqless, 1) / Rate(seqless, last);
  std::printf("last/first million cost per sample: seq'd %.2f, seq-less %.2f\n", flat_seqd,
              flat_seqless);
  std::printf("targets: seq-less >= 0.8x seq'd overall: %s; seq-less flat (<= 1.25): %s\n",
              ratio >= 0.8 ? "met" : "MISSED", flat_seqless <= 1.25 ? "met" : "MISSED");
  std::filesystem::remove_all(config.dir);
  return 0;
}

}  // namespace
}  // namespace uwb::storage

int main(int argc, char** argv) { return uwb::storage::Main(argc, argv); }
