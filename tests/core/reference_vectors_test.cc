// The 200 reference exchanges of ../shared/vectors (an independent simulator; copied to
// tests/data/) settle the conventions: who stamps what, modulo-2^40 intervals, and both
// estimators to 1e-6 tick.
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "server/core/ds_twr.h"

namespace uwb {
namespace {

using Row = std::map<std::string, std::string>;

std::vector<Row> ReadVectors() {
  std::ifstream in(UWB_VECTORS_CSV);
  EXPECT_TRUE(in) << "reference vectors not found at " << UWB_VECTORS_CSV;
  std::vector<std::string> header;
  std::vector<Row> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();  // the file has CRLF endings
    std::vector<std::string> fields;
    std::stringstream ss(line);
    for (std::string f; std::getline(ss, f, ',');) fields.push_back(f);
    if (header.empty()) {
      header = fields;
      continue;
    }
    Row row;
    for (size_t k = 0; k < header.size() && k < fields.size(); ++k) row[header[k]] = fields[k];
    rows.push_back(row);
  }
  return rows;
}

uint64_t U(const Row& r, const std::string& key) { return std::stoull(r.at(key)); }
double D(const Row& r, const std::string& key) { return std::stod(r.at(key)); }

TEST(ReferenceVectorsTest, IntervalsAndEstimatorsMatch) {
  const std::vector<Row> rows = ReadVectors();
  ASSERT_EQ(rows.size(), 200u);
  int wrapped = 0;
  for (size_t k = 0; k < rows.size(); ++k) {
    const Row& r = rows[k];
    const DsTwrTimestamps t{U(r, "poll_tx"), U(r, "poll_rx"),  U(r, "resp_tx"),
                            U(r, "resp_rx"), U(r, "final_tx"), U(r, "final_rx")};
    if (t.final_tx < t.poll_tx) ++wrapped;
    const DsTwrIntervals i = ComputeIntervals(t);
    EXPECT_EQ(i.round1, static_cast<int64_t>(U(r, "round1"))) << "row " << k;
    EXPECT_EQ(i.reply1, static_cast<int64_t>(U(r, "reply1"))) << "row " << k;
    EXPECT_EQ(i.round2, static_cast<int64_t>(U(r, "round2"))) << "row " << k;
    EXPECT_EQ(i.reply2, static_cast<int64_t>(U(r, "reply2"))) << "row " << k;
    EXPECT_NEAR(AdsTofTicks(i), D(r, "ads_tof_ticks"), 1e-6) << "row " << k;
    EXPECT_NEAR(SdsTofTicks(i), D(r, "sds_tof_ticks"), 1e-6) << "row " << k;
    EXPECT_TRUE(ValidateIntervals(i).ok()) << "row " << k << ": " << ValidateIntervals(i);
  }
  EXPECT_GE(wrapped, 20) << "the vectors wrap the initiator's counter inside ~21 exchanges";
}

TEST(ReferenceVectorsTest, AdsRecoversTrueFlightPlusHalfThePairDelay) {
  double worst_ads = 0, worst_eq9 = 0, worst_sds = 0;
  for (const Row& r : ReadVectors()) {
    const DsTwrTimestamps t{U(r, "poll_tx"), U(r, "poll_rx"),  U(r, "resp_tx"),
                            U(r, "resp_rx"), U(r, "final_tx"), U(r, "final_rx")};
    const DsTwrIntervals i = ComputeIntervals(t);
    const double pair_delay = D(r, "delay_a_ticks") + D(r, "delay_b_ticks");
    const double truth = D(r, "true_tof_ticks");
    worst_ads = std::max(worst_ads, std::abs(AdsTofTicks(i) - truth - pair_delay / 2));
    worst_eq9 = std::max(worst_eq9, std::abs(DelayCorrectedAdsTofTicks(i, pair_delay) - truth));
    worst_sds = std::max(worst_sds, std::abs(SdsTofTicks(i) - truth - pair_delay / 2));
  }
  EXPECT_LT(worst_ads, 2.0) << "ADS worst error " << worst_ads << " ticks";
  EXPECT_LT(worst_eq9, 2.0) << "eq. (9) worst error " << worst_eq9 << " ticks";
  EXPECT_GT(worst_sds, 1e5) << "SDS should be far off with long unequal replies";
}

}  // namespace
}  // namespace uwb
