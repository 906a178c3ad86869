// ADS-TWR time-of-flight throughput on one core, against a baseline measured in the same run:
// a loop that reads the same intervals and does the cheapest arithmetic on them (memory and
// loop overhead only). Prints samples/s for both and their ratio.
#include <cstdio>
#include <random>
#include <vector>

#include "benchmark/benchmark.h"
#include "server/core/ds_twr.h"

namespace uwb {
namespace {

const std::vector<DsTwrIntervals>& Intervals() {
  static const std::vector<DsTwrIntervals> data = [] {
    std::mt19937_64 rng(1);
    std::uniform_int_distribution<int64_t> reply(SecondsToTicks(100e-6), SecondsToTicks(5e-3));
    std::uniform_int_distribution<int64_t> excess(65000, 67000);
    std::vector<DsTwrIntervals> v(1 << 16);  // 2 MiB: fits in L2/L3, like a calibration chunk
    for (DsTwrIntervals& i : v) {
      i.reply1 = reply(rng);
      i.reply2 = reply(rng);
      i.round1 = i.reply1 + excess(rng);
      i.round2 = i.reply2 + excess(rng);
    }
    return v;
  }();
  return data;
}

template <typename Estimator>
void Run(benchmark::State& state, Estimator estimate) {
  const std::vector<DsTwrIntervals>& data = Intervals();
  std::vector<double> out(data.size());
  for (auto _ : state) {
    for (size_t k = 0; k < data.size(); ++k) out[k] = estimate(data[k]);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(data.size()));
}

void BM_ReadBaseline(benchmark::State& state) {
  Run(state, [](const DsTwrIntervals& i) { return static_cast<double>(i.round1 - i.reply1); });
}
void BM_AdsTof(benchmark::State& state) { Run(state, AdsTofTicks); }
void BM_SdsTof(benchmark::State& state) { Run(state, SdsTofTicks); }
void BM_DelayCorrectedAdsTof(benchmark::State& state) {
  Run(state, [](const DsTwrIntervals& i) { return DelayCorrectedAdsTofTicks(i, 65744.0); });
}

BENCHMARK(BM_ReadBaseline);
BENCHMARK(BM_AdsTof);
BENCHMARK(BM_SdsTof);
BENCHMARK(BM_DelayCorrectedAdsTof);

// Keeps each benchmark's rate so main can print the ratios.
class RateReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& run : runs) {
      auto it = run.counters.find("items_per_second");
      if (it != run.counters.end()) rates[run.benchmark_name()] = it->second.value;
    }
    ConsoleReporter::ReportRuns(runs);
  }
  std::map<std::string, double> rates;
};

}  // namespace
}  // namespace uwb

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  uwb::RateReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  const double baseline = reporter.rates["BM_ReadBaseline"];
  for (const char* name : {"BM_AdsTof", "BM_SdsTof", "BM_DelayCorrectedAdsTof"}) {
    const double rate = reporter.rates[name];
    std::printf("%-26s %8.1f M samples/s  = %.2fx the read-only baseline (%.1f M/s)\n", name,
                rate / 1e6, baseline > 0 ? rate / baseline : 0.0, baseline / 1e6);
  }
  const double ads = reporter.rates["BM_AdsTof"];
  std::printf("ADS-TWR target >= 50 M samples/s on one core: %s\n", ads >= 50e6 ? "met" : "MISSED");
  benchmark::Shutdown();
  return 0;
}
