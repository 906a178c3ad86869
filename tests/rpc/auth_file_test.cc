#include <fstream>

#include "gtest/gtest.h"
#include "server/rpc/auth.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

std::string Write(const testing::TempDir& dir, const std::string& text) {
  const std::string path = (dir.path() / "tokens").string();
  std::ofstream(path) << text;
  return path;
}

TEST(AuthFileTest, ReadsRolesTokensAndComments) {
  testing::TempDir dir("auth-file");
  absl::StatusOr<rpc::Authorizer> a = rpc::Authorizer::FromFile(
      Write(dir,
            "# site tokens\ngateway 0123456789abcdef0 gw-hall\n\noperator "
            "fedcba98765432100 # ops team\nviewer viewer-token-000000\n"));
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(a->enabled());
}

TEST(AuthFileTest, BadLinesNameTheLineAndTheRule) {
  testing::TempDir dir("auth-bad");
  const struct {
    const char* text;
    const char* expected;
  } cases[] = {
      {"admin 0123456789abcdef0\n", ":1: role 'admin' is unknown"},
      {"gateway short\n", ":1: the token is missing or shorter than 16 characters"},
      {"gateway 0123456789abcdef0\nviewer 0123456789abcdef0\n", ":2: the token is listed twice"},
      {"# nothing\n", "lists no tokens"},
  };
  for (const auto& c : cases) {
    absl::StatusOr<rpc::Authorizer> a = rpc::Authorizer::FromFile(Write(dir, c.text));
    ASSERT_FALSE(a.ok()) << c.text;
    EXPECT_NE(a.status().message().find(c.expected), std::string::npos) << a.status();
  }
  EXPECT_EQ(rpc::Authorizer::FromFile("/nonexistent/tokens").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace uwb
