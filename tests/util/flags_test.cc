#include "server/util/flags.h"

#include "gtest/gtest.h"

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

}  // namespace
}  // namespace uwb
