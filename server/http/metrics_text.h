// A writer of the Prometheus text exposition format (version 0.0.4): each family's HELP and
// TYPE lines, then its samples, label values escaped. The caller writes one family's samples
// together (the format requires it). Not thread-safe; one per scrape.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace uwb::http {

using Labels = std::vector<std::pair<std::string, std::string>>;

class MetricsText {
 public:
  // Starts a family; `type` is counter, gauge or histogram. Counter names end in _total.
  void Family(const std::string& name, const char* type, const std::string& help);
  // One sample of the current family: `name` is the family's (or, for histograms, written by
  // Histogram itself).
  void Sample(const Labels& labels, double value);
  // One histogram of the current histogram family: `counts[k]` observations <= bounds[k] (not
  // cumulative), the last entry of `counts` those above every bound.
  void Histogram(const Labels& labels, std::span<const double> bounds,
                 std::span<const int64_t> counts, double sum);

  const std::string& text() const { return out_; }

 private:
  void Line(const std::string& name, const Labels& labels, double value);

  std::string family_;
  std::string out_;
};

}  // namespace uwb::http
