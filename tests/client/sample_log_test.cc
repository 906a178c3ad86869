#include "client/sample_log.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "server/core/printable.h"

namespace uwb {
namespace {

RangingSample Sample(int k) {
  RangingSample s;
  s.initiator = absl::StrCat("A", k);
  s.responder = "B";
  s.timestamps = {uint64_t(k), 2, 3, 4, 5, kTimestampMask};
  s.time_ns = 1767225600000000000LL + k;
  s.gateway = "gw-1";
  s.seq = 1000 + k;
  s.rx_power_dbm = -81.3 - k * 0.1;
  return s;
}

std::vector<RangingSample> ReadAll(const std::string& text, std::vector<std::string>* errors) {
  std::istringstream in(text);
  absl::StatusOr<SampleLogReader> reader = SampleLogReader::Create(in);
  EXPECT_TRUE(reader.ok()) << reader.status();
  std::vector<RangingSample> out;
  if (!reader.ok()) return out;
  while (true) {
    absl::StatusOr<std::optional<RangingSample>> next = reader->Next();
    if (!next.ok()) {
      errors->push_back(std::string(next.status().message()));
      continue;
    }
    if (!next->has_value()) break;
    out.push_back(**next);
  }
  return out;
}

TEST(SampleLogTest, RoundTripIsExact) {
  std::ostringstream out;
  SampleLogWriter writer(out);
  std::vector<RangingSample> samples;
  for (int k = 0; k < 50; ++k) samples.push_back(Sample(k));
  samples[3].initiator = "needs,\"quoting\"";
  samples[4].time_ns.reset();
  samples[4].seq.reset();
  samples[4].rx_power_dbm.reset();
  samples[4].gateway.clear();
  for (const RangingSample& s : samples) writer.Write(s);
  std::vector<std::string> errors;
  EXPECT_EQ(ReadAll(out.str(), &errors), samples);
  EXPECT_TRUE(errors.empty());
}

TEST(SampleLogTest, FileRoundTrip) {
  const std::string path = ::testing::TempDir() + "/sample_log_test.csv";
  std::vector<RangingSample> samples = {Sample(1), Sample(2)};
  ASSERT_TRUE(WriteSampleLogFile(path, samples).ok());
  absl::StatusOr<SampleLog> log = ReadSampleLogFile(path);
  ASSERT_TRUE(log.ok()) << log.status();
  EXPECT_EQ(log->samples, samples);
  std::filesystem::remove(path);
}

TEST(SampleLogTest, ColumnsInAnyOrderOptionalOnesMissingUnknownIgnored) {
  const std::string text =
      "final_rx,final_tx,comment,resp_rx,resp_tx,poll_rx,poll_tx,responder,initiator\r\n"
      "6,5,hello,4,3,2,1,B,A\r\n";
  std::vector<std::string> errors;
  std::vector<RangingSample> got = ReadAll(text, &errors);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].initiator, "A");
  EXPECT_EQ(got[0].responder, "B");
  EXPECT_EQ(got[0].timestamps, (DsTwrTimestamps{1, 2, 3, 4, 5, 6}));
  EXPECT_FALSE(got[0].time_ns.has_value());
  EXPECT_FALSE(got[0].seq.has_value());
}

TEST(SampleLogTest, BadLinesAreReportedByNumberAndTheOthersKept) {
  const std::string text =
      "initiator,responder,poll_tx,poll_rx,resp_tx,resp_rx,final_tx,final_rx,seq\n"
      "A,B,1,2,3,4,5,6,1\n"
      "A,B,1,2,x3,4,5,6,2\n"             // line 3: not a number
      "A,B,1,2,3,4,5,1099511627776,3\n"  // line 4: beyond 40 bits
      "A,B,1,2,3,4,5\n"                  // line 5: too few fields
      "\n"                               // line 6: blank, skipped silently
      ",B,1,2,3,4,5,6,7\n"               // line 7: no initiator
      "A,B,1,2,3,4,5,6,8\n";
  std::vector<std::string> errors;
  std::vector<RangingSample> got = ReadAll(text, &errors);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].seq, 1u);
  EXPECT_EQ(got[1].seq, 8u);  // nothing shifted
  ASSERT_EQ(errors.size(), 4u);
  EXPECT_EQ(errors[0],
            "line 3: resp_tx = 'x3' is not accepted; expected a 40-bit tick count in "
            "[0, 1099511627775]");
  EXPECT_EQ(errors[1].rfind("line 4: final_rx = '1099511627776'", 0), 0u) << errors[1];
  EXPECT_EQ(errors[2], "line 5: 7 fields, but the header has 9");
  EXPECT_EQ(errors[3].rfind("line 7: initiator", 0), 0u) << errors[3];
}

TEST(SampleLogTest, HeaderProblemsAreClear) {
  for (const auto& [text, expected] : std::vector<std::pair<std::string, std::string>>{
           {"", "empty"},
           {"initiator,responder,poll_tx\n", "missing required column(s) poll_rx, resp_tx"},
           {"initiator,initiator,responder,poll_tx,poll_rx,resp_tx,resp_rx,final_tx,final_rx\n",
            "'initiator' appears twice"}}) {
    std::istringstream in(text);
    absl::StatusOr<SampleLogReader> reader = SampleLogReader::Create(in);
    ASSERT_FALSE(reader.ok());
    EXPECT_NE(reader.status().message().find(expected), std::string::npos) << reader.status();
  }
}

TEST(SampleLogTest, BadOptionalFieldsAreErrors) {
  const std::string text =
      "initiator,responder,poll_tx,poll_rx,resp_tx,resp_rx,final_tx,final_rx,time_ns,rx_power_dbm\n"
      "A,B,1,2,3,4,5,6,12.5,\n"
      "A,B,1,2,3,4,5,6,,nan\n"
      "A,B,1,2,3,4,5,6,-5,-90\n";
  std::vector<std::string> errors;
  std::vector<RangingSample> got = ReadAll(text, &errors);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].time_ns, -5);
  ASSERT_EQ(errors.size(), 2u);
  EXPECT_NE(errors[0].find("time_ns = '12.5'"), std::string::npos) << errors[0];
  EXPECT_NE(errors[1].find("rx_power_dbm = 'nan'"), std::string::npos) << errors[1];
}

// Found by tests/fuzz/sample_log_fuzz: a field with a byte that is not UTF-8 was echoed raw into
// its error, which a terminal, a log line or uwbctl's JSON error cannot carry.
TEST(SampleLogTest, ErrorsEchoFieldsAsValidUtf8) {
  const std::string text =
      "initiator,responder,poll_tx,poll_rx,resp_tx,resp_rx,final_tx,final_rx\n"
      "A,B,1\xff,2,3,4,5,6\n";
  std::vector<std::string> errors;
  ReadAll(text, &errors);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_TRUE(IsValidUtf8(errors[0])) << errors[0];
  EXPECT_NE(errors[0].find("poll_tx = '1\\xFF'"), std::string::npos) << errors[0];
}

TEST(SampleLogTest, MissingFileIsNotFound) {
  EXPECT_EQ(ReadSampleLogFile("/nonexistent/x.csv").status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace uwb
