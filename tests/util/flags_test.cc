#include "server/util/flags.h"

#include "gtest/gtest.h"
#include "server/core/printable.h"

namespace uwb {
namespace {

FlagSet MakeFlags() {
  return FlagSet({{"samples", "900", "exchanges per pair"},
                  {"distance", "2", "metres"},
                  {"json", "", "print JSON", true}});
}

TEST(FlagsTest, ParsesBothSpellingsDefaultsAndPositionals) {
  FlagSet f = MakeFlags();
  ASSERT_TRUE(f.Parse({"list", "--samples", "10", "--json", "--distance=3.5", "x"}).ok());
  EXPECT_EQ(*f.Int("samples", 1, 100), 10);
  EXPECT_DOUBLE_EQ(*f.Double("distance", 0, 10), 3.5);
  EXPECT_TRUE(f.Bool("json"));
  EXPECT_EQ(f.positional(), (std::vector<std::string>{"list", "x"}));
  FlagSet g = MakeFlags();
  ASSERT_TRUE(g.Parse({}).ok());
  EXPECT_EQ(*g.Int("samples", 1, 1000), 900);
  EXPECT_FALSE(g.Given("samples"));
  EXPECT_FALSE(g.Bool("json"));
}

TEST(FlagsTest, UnknownFlagListsTheAcceptedOnes) {
  FlagSet f = MakeFlags();
  const absl::Status s = f.Parse({"--sample", "3"});
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("unknown flag --sample"), std::string::npos) << s;
  EXPECT_NE(s.message().find("--samples"), std::string::npos) << s;
}

TEST(FlagsTest, BadValuesNameTheFlagTheValueAndTheRange) {
  FlagSet f = MakeFlags();
  ASSERT_TRUE(f.Parse({"--samples", "ten", "--distance", "-1"}).ok());
  EXPECT_EQ(f.Int("samples", 1, 100).status().message(),
            "--samples: 'ten' is not accepted; expected an integer in [1, 100]");
  EXPECT_EQ(f.Double("distance", 0.1, 10).status().message(),
            "--distance: '-1' is not accepted; expected a number in [0.1, 10]");
  FlagSet g = MakeFlags();
  EXPECT_FALSE(g.Parse({"--samples"}).ok());
  FlagSet h = MakeFlags();
  EXPECT_FALSE(h.Parse({"--json=maybe"}).ok());
}

// Fuzz finding (flags_fuzz): argv bytes are anything; errors quoted them raw, not UTF-8.
TEST(FlagsTest, ErrorsQuoteNamesAndValuesAsValidUtf8) {
  FlagSet unknown = MakeFlags();
  const absl::Status s =
      unknown.Parse({"--inse\xe2"
                     "cure"});
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(IsValidUtf8(std::string(s.message()))) << s;
  EXPECT_NE(s.message().find("unknown flag --inse\\xE2cure"), std::string::npos) << s;

  FlagSet values = MakeFlags();
  ASSERT_TRUE(values.Parse({"--samples", "1\xff", "--distance", "2\xc3"}).ok());
  const absl::Status i = values.Int("samples", 1, 10).status();
  EXPECT_EQ(i.message(), "--samples: '1\\xFF' is not accepted; expected an integer in [1, 10]");
  const absl::Status d = values.Double("distance", 0, 10).status();
  EXPECT_TRUE(IsValidUtf8(std::string(d.message()))) << d;
  FlagSet boolean = MakeFlags();
  const absl::Status b = boolean.Parse({"--json=\x1b[2Jyes"});
  EXPECT_EQ(b.message(), "--json: '\\u{1B}[2Jyes' is not a boolean; use true or false");
}

TEST(FlagsTest, EnvironmentNameRuleIsPrefixAndUpperCaseWithUnderscores) {
  EXPECT_EQ(FlagSet::EnvName("UWB_", "listen"), "UWB_LISTEN");
  EXPECT_EQ(FlagSet::EnvName("UWB_", "max-streams-gateway"), "UWB_MAX_STREAMS_GATEWAY");
  EXPECT_EQ(FlagSet::EnvName("UWB_", "tls-key"), "UWB_TLS_KEY");
}

TEST(FlagsTest, EnvironmentFillsWhatTheCommandLineDidNotGiveAndFlagsWin) {
  FlagSet f = MakeFlags();
  ASSERT_TRUE(f.Parse({"--samples", "10"}).ok());
  std::vector<std::string> unknown;
  ASSERT_TRUE(f.ApplyEnvironment("T_", {"T_SAMPLES=99", "T_DISTANCE=4.5", "T_JSON=true", "PATH=/x"},
                                 &unknown)
                  .ok());
  EXPECT_EQ(*f.Int("samples", 1, 100), 10) << "the flag wins";
  EXPECT_DOUBLE_EQ(*f.Double("distance", 0, 10), 4.5);
  EXPECT_TRUE(f.Bool("json"));
  EXPECT_TRUE(f.Given("distance"));
  EXPECT_EQ(f.Origin("distance"), "T_DISTANCE");
  EXPECT_EQ(f.Origin("samples"), "--samples");
  EXPECT_TRUE(unknown.empty());
}

TEST(FlagsTest, EmptyVariableIsUnsetAndUnknownOnesAreReportedNotFatal) {
  FlagSet f = MakeFlags();
  ASSERT_TRUE(f.Parse({}).ok());
  std::vector<std::string> unknown;
  ASSERT_TRUE(
      f.ApplyEnvironment("T_", {"T_SAMPLES=", "T_SAMPLE=3", "T_HELP=true", "T_"}, &unknown).ok());
  EXPECT_EQ(*f.Int("samples", 1, 1000), 900);
  EXPECT_FALSE(f.Given("samples"));
  EXPECT_EQ(unknown, (std::vector<std::string>{"T_SAMPLE", "T_HELP", "T_"}));
}

TEST(FlagsTest, BadEnvironmentValuesNameTheVariable) {
  FlagSet f = MakeFlags();
  ASSERT_TRUE(f.Parse({}).ok());
  const absl::Status bad_bool = f.ApplyEnvironment("T_", {"T_JSON=yes"}, nullptr);
  EXPECT_EQ(bad_bool.message(), "T_JSON: 'yes' is not a boolean; use true or false");
  FlagSet g = MakeFlags();
  ASSERT_TRUE(g.Parse({}).ok());
  ASSERT_TRUE(g.ApplyEnvironment("T_", {"T_SAMPLES=ten"}, nullptr).ok());
  EXPECT_EQ(g.Int("samples", 1, 100).status().message(),
            "T_SAMPLES: 'ten' is not accepted; expected an integer in [1, 100]");
}

TEST(FlagsTest, UsageWithAPrefixNamesEachVariable) {
  const std::string usage = MakeFlags().Usage("T_");
  EXPECT_NE(usage.find("[T_SAMPLES]"), std::string::npos) << usage;
  EXPECT_NE(usage.find("[T_JSON]"), std::string::npos) << usage;
  EXPECT_EQ(MakeFlags().Usage().find("T_SAMPLES"), std::string::npos);
}

TEST(FlagsTest, DashHIsHelpWhenDeclaredAndPositionalOtherwise) {
  FlagSet with_help({{"help", "", "show usage", true}});
  ASSERT_TRUE(with_help.Parse({"-h"}).ok());
  EXPECT_TRUE(with_help.Bool("help"));
  EXPECT_TRUE(with_help.positional().empty());
  FlagSet without = MakeFlags();
  ASSERT_TRUE(without.Parse({"-h"}).ok());
  EXPECT_EQ(without.positional(), (std::vector<std::string>{"-h"}));
}

TEST(FlagsTest, VersionTextNamesTheBinaryVersionAndRevision) {
  const std::string v = VersionText("uwbctl");
  EXPECT_EQ(v.rfind("uwbctl 0.", 0), 0u) << v;
  EXPECT_NE(v.find(" (git "), std::string::npos) << v;
  EXPECT_EQ(v.back(), ')') << v;
}

}  // namespace
}  // namespace uwb
