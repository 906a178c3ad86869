// Reports: the Table 1 layout combining methods, device tables and CSV exports.
#include "server/core/calibration/report.h"

#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace uwb::calibration {
namespace {

using ::testing::HasSubstr;

CalibrationResult Result(Method m, double delay, double after_m) {
  CalibrationResult r;
  r.method = m;
  r.devices = {{"A0", delay, delay * 0.01565, 0.25}, {"T,0", delay, delay * 0.01565, 0.5}};
  r.pairs = {{"A0", "T,0", 2.0, 900, 154.2, after_m, 0.023}};
  return r;
}

TEST(ReportTest, PairTableHasOneRowPerPairAndOneColumnPerMethod) {
  const std::vector<CalibrationResult> results = {Result(Method::kRough, 32872, -0.06),
                                                  Result(Method::kBest, 32880.5, 0.0004)};
  const std::string table = FormatPairTable(results);
  const std::vector<std::string> lines = absl::StrSplit(table, '\n', absl::SkipEmpty());
  ASSERT_EQ(lines.size(), 2u) << table;
  EXPECT_THAT(lines[0], HasSubstr("No (m)"));
  EXPECT_THAT(lines[0], HasSubstr("rough (m)"));
  EXPECT_THAT(lines[0], HasSubstr("best (m)"));
  EXPECT_THAT(lines[1], HasSubstr("A0->T,0"));
  EXPECT_THAT(lines[1], HasSubstr("154.2000"));
  EXPECT_THAT(lines[1], HasSubstr("-0.0600"));
  EXPECT_THAT(lines[1], HasSubstr("0.0004"));
}

TEST(ReportTest, DeviceTableShowsDelaysStandardErrorsAndRegisters) {
  const std::string table = FormatDeviceTable({Result(Method::kBest, 32880.5, 0)});
  EXPECT_THAT(table, HasSubstr("32880.500 +- 0.250"));
  EXPECT_THAT(table, HasSubstr("16440"));
}

TEST(ReportTest, CsvExportsQuoteIdsAndLeaveMissingStandardErrorsEmpty) {
  CalibrationResult r = Result(Method::kRough, 32872, -0.06);
  r.devices[0].stderr_ticks = std::numeric_limits<double>::quiet_NaN();
  const std::string devices = DeviceCsv({r});
  EXPECT_THAT(devices,
              HasSubstr("method,id,delay_ticks,delay_ns,stderr_ticks,tx_antenna_delay_ticks\n"));
  EXPECT_THAT(devices, HasSubstr("rough,A0,32872.0000,514.446800,,16436\n"));
  EXPECT_THAT(devices, HasSubstr("rough,\"T,0\","));
  const std::string pairs = PairCsv({r});
  EXPECT_THAT(pairs, HasSubstr("rough,A0,\"T,0\",2.000000,900,154.200000,-0.060000,0.023000\n"));
}

}  // namespace
}  // namespace uwb::calibration
