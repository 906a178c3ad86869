#include <fstream>

#include "gtest/gtest.h"
#include "server/core/printable.h"
#include "server/edge/auth.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

std::string Write(const test::TempDir& dir, const std::string& text) {
  const std::string path = (dir.path() / "tokens").string();
  std::ofstream(path) << text;
  return path;
}

// The principal a token file grants to `token`, through the check every RPC makes (here with
// every role allowed).
absl::StatusOr<edge::Principal> Lookup(const edge::Authorizer& a, const std::string& token) {
  return a.AuthorizeHeader(&token, "test", "test",
                           {edge::Role::kGateway, edge::Role::kOperator, edge::Role::kViewer});
}

TEST(AuthFileTest, ReadsRolesTokensAndComments) {
  test::TempDir dir("auth-file");
  absl::StatusOr<edge::Authorizer> a = edge::Authorizer::FromFile(
      Write(dir,
            "# site tokens\ngateway 0123456789abcdef0 gw-hall\n\n  # ops team\noperator "
            "fedcba98765432100\nviewer viewer-token-000000\n"));
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(a->enabled());
}

// Fuzz finding (token_file_fuzz, this stop): a token with bytes outside printable ASCII was
// listed, but no call can carry it (the HTTP edge refuses such a header, gRPC aborts on it).
TEST(AuthFileTest, ATokenWithBytesNoCallCanCarryIsRefusedWithoutShowingIt) {
  test::TempDir dir("auth-file-bytes");
  for (const std::string& token :
       {std::string("abc#defghi\xfa\xfa\xfajklmnop4113"), std::string("token-0123456789\x7f"),
        std::string("token-\x01-0123456789")}) {
    absl::StatusOr<edge::Authorizer> a =
        edge::Authorizer::FromFile(Write(dir, "operator " + token));
    ASSERT_FALSE(a.ok());
    EXPECT_EQ(a.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(a.status().message().find(":1: the token holds a byte that is not printable ASCII"),
              std::string::npos)
        << a.status();
    EXPECT_EQ(a.status().message().find("jklmnop"), std::string::npos) << "the token is shown";
  }
}

TEST(AuthFileTest, HashInsideATokenIsPartOfIt) {
  test::TempDir dir("auth-hash");
  absl::StatusOr<edge::Authorizer> a =
      edge::Authorizer::FromFile(Write(dir, "operator abc#defghijklmnop0123 ops\n"));
  ASSERT_TRUE(a.ok()) << a.status();
  const std::string bearer = "Bearer abc#defghijklmnop0123";
  absl::StatusOr<edge::Principal> p = Lookup(*a, bearer);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->name, "ops");
  EXPECT_FALSE(Lookup(*a, "Bearer abc").ok()) << "the token was cut at '#'";
}

TEST(AuthFileTest, NamedTellsAGivenNameFromAMadeUpOne) {
  test::TempDir dir("auth-named");
  absl::StatusOr<edge::Authorizer> a = edge::Authorizer::FromFile(
      Write(dir, "gateway gateway-token-0123456789 gw-hall\ngateway gateway-token-9876543210\n"));
  ASSERT_TRUE(a.ok()) << a.status();
  absl::StatusOr<edge::Principal> named = Lookup(*a, "Bearer gateway-token-0123456789");
  absl::StatusOr<edge::Principal> anonymous = Lookup(*a, "Bearer gateway-token-9876543210");
  ASSERT_TRUE(named.ok() && anonymous.ok());
  EXPECT_TRUE(named->named);
  EXPECT_EQ(named->name, "gw-hall");
  EXPECT_FALSE(anonymous->named);
  EXPECT_EQ(anonymous->name, "gateway@line2");
}

// Fuzz finding (token_file_fuzz): an unknown role was quoted raw, so bytes that are not UTF-8
// made an error a strict reader (a JSON log, a terminal) cannot take.
TEST(AuthFileTest, AnUnknownRoleIsQuotedAsValidUtf8) {
  test::TempDir dir("auth-utf8");
  const absl::StatusOr<edge::Authorizer> a =
      edge::Authorizer::FromFile(Write(dir, "  gat\xbe\xbe\x1b[2J gateway-token-0123456789\n"));
  ASSERT_FALSE(a.ok());
  EXPECT_TRUE(IsValidUtf8(std::string(a.status().message()))) << a.status();
  EXPECT_NE(a.status().message().find(":1: role 'gat\\xBE\\xBE\\u{1B}[2J' is unknown"),
            std::string::npos)
      << a.status();
}

TEST(AuthFileTest, BadLinesNameTheLineAndTheRule) {
  test::TempDir dir("auth-bad");
  const struct {
    const char* text;
    const char* expected;
  } cases[] = {
      {"admin 0123456789abcdef0\n", ":1: role 'admin' is unknown"},
      {"gateway short\n", ":1: the token is missing or shorter than 16 characters"},
      {"gateway 0123456789abcdef0\nviewer 0123456789abcdef0\n", ":2: the token is listed twice"},
      {"# nothing\n", "lists no tokens"},
      {"viewer viewer-token-000000\noperator fedcba98765432100 ops # the ops team\n",
       ":2: 7 fields where at most 3 are accepted (comments go on their own line"},
      {"operator fedcba98765432100 ops extra\n", ":1: 4 fields where at most 3"},
  };
  for (const auto& c : cases) {
    absl::StatusOr<edge::Authorizer> a = edge::Authorizer::FromFile(Write(dir, c.text));
    ASSERT_FALSE(a.ok()) << c.text;
    EXPECT_NE(a.status().message().find(c.expected), std::string::npos) << a.status();
  }
  EXPECT_EQ(edge::Authorizer::FromFile("/nonexistent/tokens").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace uwb
