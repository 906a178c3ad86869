// Log (server/util/log.h): every event is one logfmt line on stderr, whatever its values hold —
// a '\r', ESC, newline, quotes, '=' or bytes that are not UTF-8 can neither break the line nor
// forge another. stderr is captured by pointing fd 2 at a temporary file around each call.
#include "server/util/log.h"

#include <fcntl.h>
#include <stdlib.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/core/printable.h"

namespace uwb {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

// Runs `log` with fd 2 redirected to a temporary file; returns what it wrote.
template <typename F>
std::string CaptureStderr(F log) {
  char path[] = "/tmp/uwb_log_test_XXXXXX";
  const int fd = mkstemp(path);
  EXPECT_GE(fd, 0);
  if (fd < 0) return "";
  std::fflush(stderr);
  const int saved = dup(STDERR_FILENO);
  dup2(fd, STDERR_FILENO);
  log();
  std::fflush(stderr);
  dup2(saved, STDERR_FILENO);
  close(saved);
  close(fd);
  std::ifstream in(path, std::ios::binary);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  unlink(path);
  return text;
}

// A logfmt line: space-separated key=value, a value either bare (no space, quote, '=' or
// backslash) or double-quoted with \" and \\ escapes. nullopt if the line is not that.
std::optional<std::map<std::string, std::string>> ParseLogfmt(const std::string& line) {
  std::map<std::string, std::string> fields;
  size_t k = 0;
  while (k < line.size()) {
    const size_t eq = line.find('=', k);
    if (eq == std::string::npos || eq == k) return std::nullopt;
    const std::string key = line.substr(k, eq - k);
    if (key.find_first_of(" \"\\") != std::string::npos) return std::nullopt;
    k = eq + 1;
    std::string value;
    if (k < line.size() && line[k] == '"') {
      ++k;
      bool closed = false;
      while (k < line.size()) {
        const char c = line[k++];
        if (c == '"') {
          closed = true;
          break;
        }
        if (c == '\\') {
          if (k >= line.size() || (line[k] != '"' && line[k] != '\\')) return std::nullopt;
          value += line[k++];
        } else {
          value += c;
        }
      }
      if (!closed) return std::nullopt;
    } else {
      while (k < line.size() && line[k] != ' ') {
        if (line[k] == '"' || line[k] == '=' || line[k] == '\\') return std::nullopt;
        value += line[k++];
      }
    }
    if (!fields.emplace(key, value).second) return std::nullopt;  // a forged duplicate key
    if (k < line.size()) {
      if (line[k] != ' ') return std::nullopt;
      ++k;
    }
  }
  return fields;
}

bool HasRawControl(const std::string& s) {
  for (unsigned char c : s) {
    if (c < 0x20 || c == 0x7F) return true;
  }
  return false;
}

// The one line of `text` (without its '\n'); fails the test if there is not exactly one.
std::string OneLine(const std::string& text) {
  EXPECT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n') << text;
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << text;
  return text.empty() ? "" : text.substr(0, text.size() - 1);
}

class LogTest : public ::testing::Test {
 protected:
  ~LogTest() override { SetMinLogLevel(LogLevel::kInfo); }
};

// The checks below are only as strict as this parser.
TEST(LogfmtParserTest, RejectsBrokenLines) {
  EXPECT_TRUE(ParseLogfmt("a=b c=\"d e\" f=\"\\\"\"").has_value());
  for (const std::string line :
       {"a=b c=\"d", "a=b a=c", "a=b  c=d", "a=b\"c", "a=b=c", "=b", "a=b c", "a=\"x\\y\""}) {
    EXPECT_FALSE(ParseLogfmt(line).has_value()) << line;
  }
}

TEST_F(LogTest, PlainFieldsAreBare) {
  const std::string line = OneLine(CaptureStderr([] {
    Log(LogLevel::kInfo, "ingest.stream_end", {{"gateway", "gw-1"}, {"samples", 42}});
  }));
  EXPECT_THAT(line, StartsWith("ts="));
  EXPECT_THAT(line, HasSubstr(" level=info event=ingest.stream_end gateway=gw-1 samples=42"));
  auto fields = ParseLogfmt(line);
  ASSERT_TRUE(fields.has_value()) << line;
  EXPECT_EQ(fields->at("gateway"), "gw-1");
  EXPECT_EQ(fields->at("samples"), "42");
  EXPECT_EQ(fields->at("ts").size(), std::string("2024-06-01T00:00:00.000Z").size()) << line;
}

TEST_F(LogTest, HostileValueStaysOneValidLine) {
  const std::string hostile =
      "gw\r\x1B[2K level=error event=forged\nts=x key=\"v\" a=b \\ \xFF\xC0\x80 \xC2\x85 "
      "caf\xC3\xA9 \xED\xA0\x80\x7F";
  const std::string text = CaptureStderr([&] {
    Log(LogLevel::kWarning, "auth.failed", {{"peer", hostile}, {"method", "/uwb.v1.Ingest/X"}});
  });
  const std::string line = OneLine(text);
  EXPECT_TRUE(IsValidUtf8(text)) << text;
  EXPECT_FALSE(HasRawControl(line)) << line;
  auto fields = ParseLogfmt(line);
  ASSERT_TRUE(fields.has_value()) << "not logfmt: " << line;
  EXPECT_EQ(fields->at("level"), "warn");
  EXPECT_EQ(fields->at("event"), "auth.failed");
  EXPECT_EQ(fields->at("method"), "/uwb.v1.Ingest/X");
  // The value reads back as the escaped text, and nothing else became a field.
  EXPECT_EQ(fields->at("peer"), Printable(hostile));
  EXPECT_EQ(fields->size(), 5u) << line;
  EXPECT_THAT(fields->at("peer"), HasSubstr("caf\xC3\xA9"));  // valid UTF-8 is kept
}

TEST_F(LogTest, QuotesWhatWouldBreakAField) {
  struct Case {
    std::string value, shown;
  } cases[] = {
      {"", "\"\""},
      {"a b", "\"a b\""},
      {"a=b", "\"a=b\""},
      {"say \"hi\"", "\"say \\\"hi\\\"\""},
      {"back\\slash", "\"back\\\\slash\""},
      {"a\nb", "\"a\\\\nb\""},  // escaped to \n by Printable, then its backslash quoted
  };
  for (const Case& c : cases) {
    const std::string line = OneLine(CaptureStderr([&] {
      Log(LogLevel::kError, "test.value", {{"v", c.value}});
    }));
    EXPECT_THAT(line, ::testing::EndsWith(" v=" + c.shown)) << line;
    auto fields = ParseLogfmt(line);
    ASSERT_TRUE(fields.has_value()) << line;
    EXPECT_EQ(fields->at("v"), Printable(c.value)) << line;
  }
}

TEST_F(LogTest, LinesBelowTheMinimumLevelAreDropped) {
  SetMinLogLevel(LogLevel::kWarning);
  EXPECT_EQ(CaptureStderr([] { Log(LogLevel::kInfo, "test.dropped"); }), "");
  EXPECT_THAT(CaptureStderr([] { Log(LogLevel::kError, "test.kept"); }),
              HasSubstr("level=error event=test.kept\n"));
  SetMinLogLevel(LogLevel::kDebug);
  EXPECT_THAT(CaptureStderr([] { Log(LogLevel::kDebug, "test.debug"); }),
              HasSubstr("level=debug event=test.debug\n"));
}

TEST(LogLevelTest, ParsesTheFourLevelsAndNamesThemOtherwise) {
  EXPECT_EQ(*ParseLogLevel("debug"), LogLevel::kDebug);
  EXPECT_EQ(*ParseLogLevel("info"), LogLevel::kInfo);
  EXPECT_EQ(*ParseLogLevel("warn"), LogLevel::kWarning);
  EXPECT_EQ(*ParseLogLevel("warning"), LogLevel::kWarning);
  EXPECT_EQ(*ParseLogLevel("error"), LogLevel::kError);
  EXPECT_EQ(ParseLogLevel("chatty").status().message(),
            "'chatty' is not accepted; use debug, info, warn or error");
  EXPECT_FALSE(ParseLogLevel("INFO").ok());
}

}  // namespace
}  // namespace uwb
