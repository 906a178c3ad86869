// client::ReadTokenFile (--token-file of uwbctl and uwb-sim): one word, blanks around it ignored.
#include <sys/stat.h>

#include <fstream>

#include "client/connection.h"
#include "gtest/gtest.h"

namespace uwb {
namespace {

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path, std::ios::binary) << text;
  chmod(path.c_str(), 0600);
  return path;
}

TEST(TokenFileTest, ReadsTheOneWordWithoutTheBlanksAroundIt) {
  std::string warning;
  const absl::StatusOr<std::string> token =
      client::ReadTokenFile(Write("token-ok", "  \tviewer-token-0123456789\r\n"), &warning);
  ASSERT_TRUE(token.ok()) << token.status();
  EXPECT_EQ(*token, "viewer-token-0123456789");
  EXPECT_EQ(warning, "");
}

// Fuzz finding (token_file_fuzz): "\v" and "\f" inside were kept as part of the token, but the
// server's token file splits at them, so no server could ever list such a token.
TEST(TokenFileTest, EveryKindOfBlankInsideIsRefused) {
  for (const char* text : {"viewer token", "viewer\ttoken", "viewer\vtoken-0123456789",
                           "viewer\ftoken-0123456789", "a\nb", "   "}) {
    SCOPED_TRACE(text);
    const absl::StatusOr<std::string> token =
        client::ReadTokenFile(Write("token-bad", text), nullptr);
    ASSERT_FALSE(token.ok()) << *token;
    EXPECT_EQ(token.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(token.status().message().find("must hold one token"), std::string::npos)
        << token.status();
  }
}

// A token no call can carry (gRPC aborts the client on such metadata) is refused by name of the
// file and byte, never shown.
TEST(TokenFileTest, BytesOutsidePrintableAsciiAreRefused) {
  for (const std::string& text :
       {std::string("token-\xc3\xa9-0123456789"), std::string("a\x7f"), std::string("tok\x01en")}) {
    const absl::StatusOr<std::string> token =
        client::ReadTokenFile(Write("token-bytes", text), nullptr);
    ASSERT_FALSE(token.ok()) << *token;
    EXPECT_EQ(token.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(token.status().message().find("printable ASCII"), std::string::npos)
        << token.status();
    EXPECT_NE(token.status().message().find("--token-file"), std::string::npos);
  }
  EXPECT_TRUE(client::CheckTokenBytes("viewer-token-0123456789", "--token").ok());
  EXPECT_NE(client::CheckTokenBytes("t\xff", "--token").message().find("0xFF at position 1"),
            absl::string_view::npos);
}

TEST(TokenFileTest, AMissingFileIsNamed) {
  const absl::StatusOr<std::string> token = client::ReadTokenFile("/nonexistent/token", nullptr);
  EXPECT_EQ(token.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(token.status().message().find("--token-file: cannot read '/nonexistent/token'"),
            std::string::npos);
}

}  // namespace
}  // namespace uwb
