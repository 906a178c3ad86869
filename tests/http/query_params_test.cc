// Time and integer query parameters: RFC 3339 and Unix ns accepted, the rest refused by name.
#include "server/http/query_params.h"

#include "gtest/gtest.h"

namespace uwb::http {
namespace {

TEST(QueryParamsTest, TimesAsRfc3339OrUnixNanoseconds) {
  EXPECT_EQ(*ParseTimeParam("from", "1765675800000000000"), 1765675800000000000);
  EXPECT_EQ(*ParseTimeParam("from", "-5"), -5);
  EXPECT_EQ(*ParseTimeParam("from", "2026-12-14T01:30:00Z"), 1797211800000000000);
  EXPECT_EQ(*ParseTimeParam("from", "2026-12-14T02:30:00.000000001+01:00"), 1797211800000000001);
  EXPECT_EQ(*ParseTimeParam("to", "1970-01-01T00:00:00.5Z"), 500'000'000);
  for (const char* bad : {"", "yesterday", "2026-12-14", "2026-12-14T01:30:00", "12x",
                          "99999999999999999999", "3000-01-01T00:00:00Z"}) {
    absl::StatusOr<int64_t> t = ParseTimeParam("to", bad);
    ASSERT_FALSE(t.ok()) << bad;
    EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(t.status().message().find(std::string("to='") + bad + "'"), std::string::npos)
        << t.status().message();
    EXPECT_NE(t.status().message().find("RFC 3339"), std::string::npos);
  }
}

TEST(QueryParamsTest, IntegersWithinTheirRange) {
  EXPECT_EQ(*ParseIntParam("limit", "10", 0, 100), 10);
  for (const char* bad : {"-1", "101", "ten", ""}) {
    absl::StatusOr<int64_t> v = ParseIntParam("limit", bad, 0, 100);
    ASSERT_FALSE(v.ok()) << bad;
    EXPECT_NE(v.status().message().find("0..100"), std::string::npos);
  }
}

}  // namespace
}  // namespace uwb::http
