// The Prometheus text writer: HELP/TYPE per family, label escaping, cumulative histograms.
#include "server/http/metrics_text.h"

#include <array>

#include "gtest/gtest.h"

namespace uwb::http {
namespace {

TEST(MetricsTextTest, WritesFamiliesSamplesAndEscapedLabels) {
  MetricsText m;
  m.Family("uwb_things_total", "counter", "Things\nseen \\ counted");
  m.Sample({{"gateway", "a\"b\\c\nd"}}, 3);
  m.Sample({}, 0.25);
  EXPECT_EQ(m.text(),
            "# HELP uwb_things_total Things\\nseen \\\\ counted\n"
            "# TYPE uwb_things_total counter\n"
            "uwb_things_total{gateway=\"a\\\"b\\\\c\\nd\"} 3\n"
            "uwb_things_total 0.25\n");
}

TEST(MetricsTextTest, HistogramBucketsAreCumulativeWithInfAndCount) {
  MetricsText m;
  m.Family("uwb_latency_seconds", "histogram", "Latency");
  const std::array<double, 2> bounds = {0.001, 0.5};
  const std::array<int64_t, 3> counts = {2, 3, 1};  // 1 above every bound
  m.Histogram({{"status", "ok"}}, bounds, counts, 1.5);
  EXPECT_EQ(m.text(),
            "# HELP uwb_latency_seconds Latency\n"
            "# TYPE uwb_latency_seconds histogram\n"
            "uwb_latency_seconds_bucket{status=\"ok\",le=\"0.001\"} 2\n"
            "uwb_latency_seconds_bucket{status=\"ok\",le=\"0.5\"} 5\n"
            "uwb_latency_seconds_bucket{status=\"ok\",le=\"+Inf\"} 6\n"
            "uwb_latency_seconds_sum{status=\"ok\"} 1.5\n"
            "uwb_latency_seconds_count{status=\"ok\"} 6\n");
}

}  // namespace
}  // namespace uwb::http
