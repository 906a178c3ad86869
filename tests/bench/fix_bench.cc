// One tag fix, 8 anchors in 3D (the `site --3d` layout: alternating heights on a 20 x 15 x 3 m
// room), on one core: the plain LM fix (SolveFix), and the checked fix (SolveCheckedFix) with
// line-of-sight ranges and with one NLOS range (+0.5 m, the subset search runs). Baseline in the
// same run: the paper's closed form alone (LinearFix). Prints ns per fix and the ratio against
// the 3 us target of issue 10.
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "benchmark/benchmark.h"
#include "server/core/positioning/checked_fix.h"

namespace uwb::positioning {
namespace {

constexpr int kCases = 256;

// kCases tags at random places, their ranges with 2.3 cm noise; `nlos_m` added to anchor 3.
std::vector<std::vector<AnchorRange>> Cases(double nlos_m) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> x(1, 19), y(1, 14), z(0.8, 1.8);
  std::normal_distribution<double> noise(0, 0.023);
  const double perimeter = 70;
  std::vector<Eigen::Vector3d> anchors;
  for (int k = 0; k < 8; ++k) {
    const double s = perimeter * k / 8;
    Eigen::Vector3d p = s < 20   ? Eigen::Vector3d(s, 0, 0)
                        : s < 35 ? Eigen::Vector3d(20, s - 20, 0)
                        : s < 55 ? Eigen::Vector3d(55 - s, 15, 0)
                                 : Eigen::Vector3d(0, 70 - s, 0);
    p.z() = k % 2 == 0 ? 2.7 : 0.3;
    anchors.push_back(p);
  }
  std::vector<std::vector<AnchorRange>> out;
  for (int c = 0; c < kCases; ++c) {
    const Eigen::Vector3d tag(x(rng), y(rng), z(rng));
    std::vector<AnchorRange> ranges;
    for (int k = 0; k < 8; ++k) {
      const double r = (tag - anchors[k]).norm() + noise(rng) + (k == 3 ? nlos_m : 0.0);
      ranges.push_back({"A" + std::to_string(k), anchors[k], r});
    }
    out.push_back(std::move(ranges));
  }
  return out;
}

const Site& TheSite() {
  static const Site site = [] {
    std::vector<Eigen::Vector3d> a;
    const auto cases = Cases(0);  // kept: a range-for over Cases(0)[0] would dangle
    for (const AnchorRange& r : cases[0]) a.push_back(r.anchor_m);
    return MakeSite(a);
  }();
  return site;
}

template <typename Solve>
void Run(benchmark::State& state, double nlos_m, Solve solve) {
  const std::vector<std::vector<AnchorRange>> cases = Cases(nlos_m);
  size_t k = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(solve(cases[k]));
    k = (k + 1) % cases.size();
  }
  state.SetItemsProcessed(state.iterations());
}

FixOptions ThreeD() {
  FixOptions o;
  o.range_sigma_m = 0.023;
  return o;
}

void BM_LinearFix(benchmark::State& state) {
  Run(state, 0, [](const std::vector<AnchorRange>& r) { return LinearFix(r, ThreeD()).ok(); });
}
void BM_SolveFix(benchmark::State& state) {
  Run(state, 0, [](const std::vector<AnchorRange>& r) { return SolveFix(r, ThreeD()).ok(); });
}
void BM_CheckedFixLos(benchmark::State& state) {
  Run(state, 0, [](const std::vector<AnchorRange>& r) {
    return SolveCheckedFix(r, TheSite(), ThreeD()).ok();
  });
}
void BM_CheckedFixOneNlos(benchmark::State& state) {
  Run(state, 0.5, [](const std::vector<AnchorRange>& r) {
    return SolveCheckedFix(r, TheSite(), ThreeD()).ok();
  });
}

BENCHMARK(BM_LinearFix);
BENCHMARK(BM_SolveFix);
BENCHMARK(BM_CheckedFixLos);
BENCHMARK(BM_CheckedFixOneNlos);

class NsReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) ns_[r.benchmark_name()] = r.GetAdjustedCPUTime();
  }
  std::map<std::string, double> ns_;
};

}  // namespace
}  // namespace uwb::positioning

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  uwb::positioning::NsReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  const auto& ns = reporter.ns_;
  auto get = [&](const char* name) {
    auto it = ns.find(name);
    return it == ns.end() ? 0.0 : it->second;
  };
  const double linear = get("BM_LinearFix");
  std::printf("\n8 anchors, 3D, one core (ns per fix; target 3000 for one fix):\n");
  for (const char* name : {"BM_SolveFix", "BM_CheckedFixLos", "BM_CheckedFixOneNlos"}) {
    std::printf("  %-22s %8.0f ns  = %5.2f x the closed form (%.0f ns), %4.2f x the target\n", name,
                get(name), linear > 0 ? get(name) / linear : 0, linear, get(name) / 3000);
  }
  return 0;
}
