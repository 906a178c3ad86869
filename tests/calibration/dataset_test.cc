// CalibrationDataset: compact storage that reproduces the estimators, counting what it drops.
#include "server/core/calibration/dataset.h"

#include "gtest/gtest.h"
#include "server/core/dw1000_time.h"

namespace uwb::calibration {
namespace {

// An exchange of the delay model: R = P + T_dAB + 2 ToF, with some drift on round2.
DsTwrIntervals Exchange(int64_t reply1, int64_t reply2, int64_t excess1, int64_t excess2) {
  return {reply1 + excess1, reply1, reply2 + excess2, reply2};
}

// Float replies are exact to 2 ticks at 300 us and to ~4 k ticks at 0.9 s; ToFs depend on them
// only through the drift (b - a) / S, so the error is ~1e-6 tick at ms replies and ~1e-2 tick
// (50 um) at 0.9 s with 40 ppm of drift.
TEST(DatasetTest, CompactSamplesReproduceAdsAndEq9) {
  CalibrationDataset data;
  const std::vector<DsTwrIntervals> exchanges = {
      Exchange(19'168'000, 31'948'000, 65'813, 66'021),              // 300 / 500 us replies
      Exchange(57'000'000'000, 60'000'000'000, 65'800, 2'465'800)};  // ~0.9 s, 40 ppm drift
  for (const DsTwrIntervals& i : exchanges) data.Add("A", "B", i, 2.0);
  ASSERT_EQ(data.pairs().size(), 1u);
  const PairData& pair = data.pairs()[0];
  ASSERT_EQ(pair.samples.size(), 2u);
  for (size_t k = 0; k < exchanges.size(); ++k) {
    const DsTwrIntervals stored = pair.samples[k].Intervals();
    EXPECT_EQ(stored.round1 - stored.reply1, exchanges[k].round1 - exchanges[k].reply1);
    EXPECT_EQ(stored.round2 - stored.reply2, exchanges[k].round2 - exchanges[k].reply2);
    const double tolerance = k == 0 ? 1e-5 : 1e-2;
    EXPECT_NEAR(AdsTofTicks(stored), AdsTofTicks(exchanges[k]), tolerance);
    EXPECT_NEAR(DelayCorrectedAdsTofTicks(stored, 65'700),
                DelayCorrectedAdsTofTicks(exchanges[k], 65'700), tolerance);
  }
}

TEST(DatasetTest, InvalidAndUnreferencedSamplesAreCountedNotStored) {
  CalibrationDataset data;
  data.Add("A", "B", Exchange(19'168'000, 31'948'000, 65'813, 66'021), 2.0);
  data.Add("A", "B", {100, 19'168'000, 31'948'000, 31'948'000}, 2.0);  // round1 < reply1
  data.Add("A", "A", Exchange(19'168'000, 31'948'000, 65'813, 66'021), 2.0);
  data.Add("A", "C", Exchange(19'168'000, 31'948'000, 65'813, 66'021), std::nullopt);
  data.Add("A", "B", Exchange(19'168'000, 31'948'000, 65'813, 66'021), -1.0);
  EXPECT_EQ(data.samples(), 1);
  EXPECT_EQ(data.invalid_samples(), 3);
  EXPECT_EQ(data.unreferenced_samples(), 1);
  EXPECT_EQ(data.FindDevice("C"), -1) << "an unreferenced sample must not register a device";
  ASSERT_EQ(data.rejection_examples().size(), 3u);
  EXPECT_NE(data.rejection_examples()[0].find("round1"), std::string::npos)
      << data.rejection_examples()[0];
  EXPECT_NE(data.rejection_examples()[1].find("itself"), std::string::npos);
}

TEST(DatasetTest, OrderedPairsAndPerSampleReferencesOnlyWhenTheyVary) {
  CalibrationDataset data;
  const DsTwrIntervals i = Exchange(19'168'000, 31'948'000, 65'813, 66'021);
  data.Add("A", "B", i, 2.0);
  data.Add("A", "B", i, 2.0);
  data.Add("B", "A", i, 2.0);
  data.Add("A", "C", i, 3.0);
  data.Add("A", "C", i, 5.0);
  ASSERT_EQ(data.pairs().size(), 3u);
  EXPECT_TRUE(data.pairs()[0].reference_m.empty());
  EXPECT_EQ(data.pairs()[1].initiator, data.FindDevice("B"));
  const PairData& ac = data.pairs()[2];
  ASSERT_EQ(ac.reference_m.size(), 2u);
  EXPECT_DOUBLE_EQ(ac.ReferenceM(0), 3.0);
  EXPECT_DOUBLE_EQ(ac.ReferenceM(1), 5.0);
  EXPECT_DOUBLE_EQ(ac.MeanReferenceM(), 4.0);
}

TEST(DatasetTest, SixteenBytesPerSampleOnceShrunk) {
  CalibrationDataset data;
  const int a = data.DeviceIndex("A"), b = data.DeviceIndex("B");
  const int n = 10'000;
  for (int k = 0; k < n; ++k) {
    data.Add(a, b, Exchange(19'168'000 + k, 31'948'000, 65'813, 66'021), 2.0);
  }
  data.Shrink();
  const double per_sample = static_cast<double>(data.MemoryBytes()) / n;
  EXPECT_LE(per_sample, 16.1) << "bytes per sample: " << per_sample;
}

}  // namespace
}  // namespace uwb::calibration
