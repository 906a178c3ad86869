// The one table of methods: complete, unambiguous, and the source of names, errors and docs.
#include "server/core/calibration/methods.h"

#include <fstream>
#include <set>
#include <sstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace uwb::calibration {
namespace {

using ::testing::HasSubstr;

TEST(MethodsTest, EveryMethodHasOneRowAndOneName) {
  std::set<std::string> names;
  std::set<Method> methods;
  for (const MethodInfo& info : MethodTable()) {
    EXPECT_TRUE(names.insert(info.name).second) << info.name;
    EXPECT_TRUE(methods.insert(info.method).second) << info.name;
    EXPECT_EQ(&InfoOf(info.method), &info) << info.name;
    EXPECT_EQ(ParseMethod(info.name).value_or(Method::kNone), info.method) << info.name;
    EXPECT_FALSE(std::string(info.summary).empty()) << info.name;
  }
  // The enum's last value is kBest: a value added after it without a row shows here.
  EXPECT_EQ(methods.size(), static_cast<size_t>(Method::kBest) + 1);
}

TEST(MethodsTest, ErrorsListEveryName) {
  const absl::Status s = ParseMethod("magic").status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("'magic'"));
  EXPECT_THAT(std::string(s.message()), HasSubstr(MethodNameList()));
  EXPECT_EQ(MethodNameList(), "none, rough, official, paper or best");
}

// The README's table of methods ("Calibration methods") has a row per method of the table.
TEST(MethodsTest, TheReadmeDocumentsEveryMethod) {
  std::ifstream in(UWB_README);
  ASSERT_TRUE(in) << UWB_README;
  std::stringstream text;
  text << in.rdbuf();
  for (const MethodInfo& info : MethodTable()) {
    EXPECT_THAT(text.str(), HasSubstr("| `" + std::string(info.name) + "` |")) << info.name;
  }
}

}  // namespace
}  // namespace uwb::calibration
