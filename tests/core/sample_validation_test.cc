// The checks every sample meets before it is stored: each names the field at fault and what
// would be accepted (the gateway's operator reads it), and a valid sample passes.
#include "server/core/sample_validation.h"

#include "gtest/gtest.h"

namespace uwb {
namespace {

// One exchange with 300 us replies and a 10 ns flight (640 ticks), on two unrelated clocks.
RangingSample Valid() {
  constexpr uint64_t kReply = 19'170'000, kTwoFlights = 1'280;
  RangingSample s;
  s.initiator = "T0";
  s.responder = "A-1.b:2";
  s.timestamps.poll_tx = 1'000'000;
  s.timestamps.poll_rx = 700'000'000;
  s.timestamps.resp_tx = s.timestamps.poll_rx + kReply;
  s.timestamps.resp_rx = s.timestamps.poll_tx + kReply + kTwoFlights;
  s.timestamps.final_tx = s.timestamps.resp_rx + kReply;
  s.timestamps.final_rx = s.timestamps.resp_tx + kReply + kTwoFlights;
  s.seq = 7;
  s.rx_power_dbm = -80;
  return s;
}

std::string FieldOf(const RangingSample& s) {
  const std::optional<SampleProblem> problem = ValidateSample(s);
  return problem ? problem->field : "(none)";
}

TEST(SampleValidationTest, AValidSamplePasses) { EXPECT_EQ(FieldOf(Valid()), "(none)"); }

TEST(SampleValidationTest, DeviceIdsAreOneTo64CharactersOfTheAcceptedSet) {
  EXPECT_FALSE(DeviceIdProblem("A0").has_value());
  EXPECT_FALSE(DeviceIdProblem(std::string(64, 'x')).has_value());
  const std::optional<std::string> empty = DeviceIdProblem("");
  ASSERT_TRUE(empty.has_value());
  EXPECT_NE(empty->find("1 to 64"), std::string::npos) << *empty;
  EXPECT_TRUE(DeviceIdProblem(std::string(65, 'x')).has_value());
  const std::optional<std::string> space = DeviceIdProblem("A 0");
  ASSERT_TRUE(space.has_value());
  EXPECT_NE(space->find("contains ' '"), std::string::npos) << *space;
  const std::optional<std::string> utf8 = DeviceIdProblem("A\xc3\xa9");  // é: one character
  ASSERT_TRUE(utf8.has_value());
  EXPECT_NE(utf8->find("contains '\xc3\xa9'"), std::string::npos) << *utf8;
  // Issue 25: "." and ".." were accepted, and no URL can name them.
  for (const char* dots : {".", ".."}) {
    const std::optional<std::string> problem = DeviceIdProblem(dots);
    ASSERT_TRUE(problem.has_value()) << dots;
    EXPECT_NE(problem->find("URLs cannot name it"), std::string::npos) << *problem;
  }
  EXPECT_FALSE(DeviceIdProblem("...").has_value());
  EXPECT_FALSE(DeviceIdProblem(".A").has_value());
}

TEST(SampleValidationTest, EachProblemNamesItsField) {
  RangingSample s = Valid();
  s.initiator = "";
  EXPECT_EQ(FieldOf(s), "initiator");
  s = Valid();
  s.responder = "T0";
  EXPECT_EQ(FieldOf(s), "responder");  // ranging with itself
  s = Valid();
  s.timestamps.final_rx = uint64_t{1} << 40;
  EXPECT_EQ(FieldOf(s), "final_rx");
  s = Valid();
  s.seq = uint64_t{1} << 62;
  EXPECT_EQ(FieldOf(s), "seq");
  s = Valid();
  s.rx_power_dbm = 60;
  EXPECT_EQ(FieldOf(s), "rx_power_dbm");
  s = Valid();
  s.timestamps.resp_tx = s.timestamps.poll_rx + 10;  // a 160 ps reply
  EXPECT_EQ(FieldOf(s), "reply1");
  s = Valid();
  s.timestamps.resp_rx = s.timestamps.poll_tx + 1'000;  // the round ends before the reply
  const std::optional<SampleProblem> round = ValidateSample(s);
  ASSERT_TRUE(round.has_value());
  EXPECT_EQ(round->field, "round1") << round->reason;
}

TEST(SampleValidationTest, ReasonsCarryOnlyValidUtf8) {
  RangingSample s = Valid();
  s.initiator = "T\xff";
  const std::optional<SampleProblem> problem = ValidateSample(s);
  ASSERT_TRUE(problem.has_value());
  EXPECT_EQ(problem->field, "initiator");
  EXPECT_EQ(problem->reason.find('\xff'), std::string::npos) << "the raw byte is escaped";
}

}  // namespace
}  // namespace uwb
