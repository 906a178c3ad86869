// Printable, Utf8SequenceLength and IsValidUtf8 (server/core/printable.h), and the id problems of
// DeviceIdProblem that quote ids through them: valid UTF-8 is kept, controls and bytes that are
// not UTF-8 are escaped, and the result is always valid UTF-8.
#include "server/core/printable.h"

#include <cstdint>
#include <random>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/core/sample_validation.h"

namespace uwb {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// Byte-exact text for expectations and failure messages.
std::string Hex(const std::string& s) {
  std::string out;
  char buf[8];
  for (unsigned char c : s) {
    std::snprintf(buf, sizeof buf, "%02X ", c);
    out += buf;
  }
  return out;
}

// Independent reference: the well-formed byte sequences of the Unicode standard (table 3-7).
size_t ReferenceSequenceLength(const std::string& s) {
  if (s.empty()) return 0;
  const auto b = [&](size_t k) -> int {
    return k < s.size() ? static_cast<unsigned char>(s[k]) : -1;
  };
  const auto in = [](int v, int lo, int hi) { return v >= lo && v <= hi; };
  const int b0 = b(0);
  if (b0 <= 0x7F) return 1;
  if (in(b0, 0xC2, 0xDF)) return in(b(1), 0x80, 0xBF) ? 2 : 0;
  int lo1 = 0x80, hi1 = 0xBF;
  size_t length = 0;
  if (b0 == 0xE0) {
    lo1 = 0xA0, length = 3;
  } else if (in(b0, 0xE1, 0xEC) || in(b0, 0xEE, 0xEF)) {
    length = 3;
  } else if (b0 == 0xED) {
    hi1 = 0x9F, length = 3;
  } else if (b0 == 0xF0) {
    lo1 = 0x90, length = 4;
  } else if (in(b0, 0xF1, 0xF3)) {
    length = 4;
  } else if (b0 == 0xF4) {
    hi1 = 0x8F, length = 4;
  } else {
    return 0;
  }
  if (!in(b(1), lo1, hi1)) return 0;
  for (size_t k = 2; k < length; ++k) {
    if (!in(b(k), 0x80, 0xBF)) return 0;
  }
  return length;
}

// No raw C0 control, DEL or C1 control (U+0080..U+009F, encoded C2 80..C2 9F) in `s`.
bool HasRawControl(const std::string& s) {
  for (size_t k = 0; k < s.size(); ++k) {
    const unsigned char c = static_cast<unsigned char>(s[k]);
    if (c < 0x20 || c == 0x7F) return true;
    if (c == 0xC2 && k + 1 < s.size() && static_cast<unsigned char>(s[k + 1]) >= 0x80 &&
        static_cast<unsigned char>(s[k + 1]) <= 0x9F) {
      return true;
    }
  }
  return false;
}

TEST(PrintableTest, KeepsAscii) {
  std::string ascii;
  for (int c = 0x20; c < 0x7F; ++c) ascii += static_cast<char>(c);
  EXPECT_EQ(Printable(ascii), ascii);
  EXPECT_EQ(Printable(""), "");
  EXPECT_EQ(Printable("gw-1 'quoted' \\ back"), "gw-1 'quoted' \\ back");
}

TEST(PrintableTest, KeepsMultiByteCharacters) {
  // 2 bytes (U+00E9, U+00A0 the first non-control after C1), 3 bytes (U+20AC, U+FFFD, U+E000
  // after the surrogates), 4 bytes (U+1F600, U+10FFFF the last code point).
  for (const std::string s : {"\xC3\xA9", "\xC2\xA0", "\xE2\x82\xAC", "\xEF\xBF\xBD",
                              "\xEE\x80\x80", "\xF0\x9F\x98\x80", "\xF4\x8F\xBF\xBF"}) {
    EXPECT_EQ(Printable(s), s) << Hex(s);
    EXPECT_EQ(Printable("a" + s + "b"), "a" + s + "b") << Hex(s);
    EXPECT_EQ(Utf8SequenceLength(s), s.size()) << Hex(s);
    EXPECT_TRUE(IsValidUtf8(s)) << Hex(s);
  }
  EXPECT_EQ(Printable("caf\xC3\xA9 \xE2\x82\xAC"
                      "5 \xF0\x9F\x98\x80"),
            "caf\xC3\xA9 \xE2\x82\xAC"
            "5 \xF0\x9F\x98\x80");
}

TEST(PrintableTest, EscapesNewlineReturnAndTab) {
  EXPECT_EQ(Printable("a\nb"), "a\\nb");
  EXPECT_EQ(Printable("a\rb"), "a\\rb");
  EXPECT_EQ(Printable("a\tb"), "a\\tb");
  EXPECT_EQ(Printable("\r\n\t"), "\\r\\n\\t");
}

TEST(PrintableTest, EscapesOtherControls) {
  EXPECT_EQ(Printable("\x1B[31mred"), "\\u{1B}[31mred");
  EXPECT_EQ(Printable(std::string("a\0b", 3)), "a\\u{0}b");
  EXPECT_EQ(Printable("\x7F"), "\\u{7F}");
  EXPECT_EQ(Printable("\x01\x1F"), "\\u{1}\\u{1F}");
  // C1 controls are valid UTF-8 but still controls (U+0085 NEL, U+009B CSI, U+0080, U+009F).
  EXPECT_EQ(Printable("\xC2\x85"), "\\u{85}");
  EXPECT_EQ(Printable("\xC2\x9B"
                      "2J"),
            "\\u{9B}2J");
  EXPECT_EQ(Printable("\xC2\x80\xC2\x9F"), "\\u{80}\\u{9F}");
  for (int c = 0; c < 0x20; ++c) {
    const std::string out = Printable(std::string(1, static_cast<char>(c)));
    EXPECT_FALSE(HasRawControl(out)) << c;
    EXPECT_EQ(out[0], '\\') << c;
  }
}

TEST(PrintableTest, EscapesInvalidBytesOneByOne) {
  struct Case {
    std::string in, out;
  } cases[] = {
      {"\x80", "\\x80"},  // lone continuation byte
      {"a\xBF"
       "b",
       "a\\xBFb"},                                            // lone continuation in text
      {"\xE2\x82", "\\xE2\\x82"},                             // truncated 3-byte sequence
      {"\xE2\x82z", "\\xE2\\x82z"},                           // interrupted 3-byte sequence
      {"\xF0\x9F\x98", "\\xF0\\x9F\\x98"},                    // truncated 4-byte sequence
      {"\xC3", "\\xC3"},                                      // truncated at the end
      {"\xC0\x80", "\\xC0\\x80"},                             // overlong NUL
      {"\xC1\xBF", "\\xC1\\xBF"},                             // overlong U+007F
      {"\xE0\x80\xAF", "\\xE0\\x80\\xAF"},                    // overlong '/'
      {"\xF0\x8F\xBF\xBF", "\\xF0\\x8F\\xBF\\xBF"},           // overlong U+FFFF
      {"\xED\xA0\x80", "\\xED\\xA0\\x80"},                    // surrogate U+D800
      {"\xED\xBF\xBF", "\\xED\\xBF\\xBF"},                    // surrogate U+DFFF
      {"\xF4\x90\x80\x80", "\\xF4\\x90\\x80\\x80"},           // U+110000, past U+10FFFF
      {"\xF8\x88\x80\x80\x80", "\\xF8\\x88\\x80\\x80\\x80"},  // 5-byte form
      {"\xFE\xFF", "\\xFE\\xFF"},
      {"\xC3\xA9\xFF\xC3\xA9", "\xC3\xA9\\xFF\xC3\xA9"},  // valid neighbours are kept
  };
  for (const Case& c : cases) {
    EXPECT_EQ(Printable(c.in), c.out) << Hex(c.in);
    EXPECT_FALSE(IsValidUtf8(c.in)) << Hex(c.in);
    EXPECT_TRUE(IsValidUtf8(Printable(c.in))) << Hex(c.in);
  }
  EXPECT_EQ(Utf8SequenceLength("\xC0\x80"), 0u);
  EXPECT_EQ(Utf8SequenceLength("\xED\xA0\x80"), 0u);
  EXPECT_EQ(Utf8SequenceLength("\xF4\x90\x80\x80"), 0u);
  EXPECT_EQ(Utf8SequenceLength("\x80"), 0u);
  EXPECT_EQ(Utf8SequenceLength(""), 0u);
  EXPECT_TRUE(IsValidUtf8(""));
}

// Every first and second byte, with third and fourth bytes at the edges of the continuation
// range and outside it, against the standard's table.
TEST(Utf8SequenceLengthTest, AgreesWithTheStandardsTable) {
  const unsigned char tails[] = {0x00, 0x41, 0x7F, 0x80, 0x8F, 0x90, 0x9F,
                                 0xA0, 0xBF, 0xC0, 0xC2, 0xF4, 0xFF};
  int mismatches = 0;
  for (int b0 = 0; b0 < 256; ++b0) {
    for (int b1 = 0; b1 < 256; ++b1) {
      for (unsigned char b2 : tails) {
        for (unsigned char b3 : tails) {
          const std::string s = {static_cast<char>(b0), static_cast<char>(b1),
                                 static_cast<char>(b2), static_cast<char>(b3)};
          for (size_t n = 1; n <= 4; ++n) {
            const std::string prefix = s.substr(0, n);
            const size_t expected = ReferenceSequenceLength(prefix);
            const size_t actual = Utf8SequenceLength(prefix);
            if (expected != actual && ++mismatches <= 10) {
              ADD_FAILURE() << Hex(prefix) << ": expected " << expected << ", actual " << actual;
            }
          }
        }
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
}

TEST(PrintableTest, RandomBytesGiveValidUtf8WithoutControls) {
  std::mt19937_64 rng(20240601);
  // Biased towards bytes that start or continue sequences, so that valid multi-byte
  // characters, near misses and controls all occur.
  const unsigned char interesting[] = {0x00, 0x09, 0x0A, 0x0D, 0x1B, 0x7F, 0x80, 0x85,
                                       0x9F, 0xA0, 0xBF, 0xC0, 0xC2, 0xC3, 0xDF, 0xE0,
                                       0xE2, 0xED, 0xEF, 0xF0, 0xF4, 0xF5, 0xFF};
  int kept_multibyte = 0;
  for (int round = 0; round < 5000; ++round) {
    const size_t length = rng() % 40;
    std::string s;
    for (size_t k = 0; k < length; ++k) {
      const uint64_t r = rng();
      s += static_cast<char>(r % 3 == 0 ? interesting[(r >> 8) % sizeof interesting]
                                        : static_cast<unsigned char>(r >> 16));
    }
    const std::string out = Printable(s);
    ASSERT_TRUE(IsValidUtf8(out)) << Hex(s) << "-> " << Hex(out);
    ASSERT_FALSE(HasRawControl(out)) << Hex(s) << "-> " << Hex(out);
    // The output is already printable: a second pass keeps it.
    ASSERT_EQ(Printable(out), out) << Hex(s);
    // Valid input without controls is kept as is.
    if (IsValidUtf8(s) && !HasRawControl(s)) {
      ASSERT_EQ(out, s) << Hex(s);
    }
    for (unsigned char c : out) kept_multibyte += c >= 0x80;
  }
  EXPECT_GT(kept_multibyte, 0) << "the generator made no character that is kept as UTF-8";
}

TEST(PrintableTest, RandomCodePointsAreKeptUnlessControls) {
  std::mt19937 rng(7);
  for (int round = 0; round < 3000; ++round) {
    uint32_t cp = rng() % 0x110000;
    if (cp >= 0xD800 && cp <= 0xDFFF) cp -= 0x800;
    std::string s;
    if (cp < 0x80) {
      s = {static_cast<char>(cp)};
    } else if (cp < 0x800) {
      s = {static_cast<char>(0xC0 | (cp >> 6)), static_cast<char>(0x80 | (cp & 0x3F))};
    } else if (cp < 0x10000) {
      s = {static_cast<char>(0xE0 | (cp >> 12)), static_cast<char>(0x80 | ((cp >> 6) & 0x3F)),
           static_cast<char>(0x80 | (cp & 0x3F))};
    } else {
      s = {static_cast<char>(0xF0 | (cp >> 18)), static_cast<char>(0x80 | ((cp >> 12) & 0x3F)),
           static_cast<char>(0x80 | ((cp >> 6) & 0x3F)), static_cast<char>(0x80 | (cp & 0x3F))};
    }
    ASSERT_EQ(Utf8SequenceLength(s), s.size()) << std::hex << cp;
    const bool control = cp < 0x20 || cp == 0x7F || (cp >= 0x80 && cp < 0xA0);
    if (!control) {
      ASSERT_EQ(Printable(s), s) << std::hex << cp;
    }
  }
}

// --- DeviceIdProblem quotes the id through Printable -------------------------------------

std::string ProblemOf(const std::string& id) {
  std::optional<std::string> problem = DeviceIdProblem(id);
  EXPECT_TRUE(problem.has_value()) << Hex(id);
  return problem.value_or("");
}

TEST(DeviceIdProblemTest, AcceptsTheIdAlphabetUpTo64Bytes) {
  EXPECT_EQ(DeviceIdProblem("A0"), std::nullopt);
  EXPECT_EQ(DeviceIdProblem("gw-1.site_2:x"), std::nullopt);
  EXPECT_EQ(DeviceIdProblem(std::string(64, 'a')), std::nullopt);
  EXPECT_THAT(ProblemOf(std::string(65, 'a')), HasSubstr("65 bytes"));
  EXPECT_THAT(ProblemOf(""), HasSubstr("0 bytes"));
}

TEST(DeviceIdProblemTest, NamesAMultiByteCharacterWhole) {
  for (const std::string ch : {"\xC3\xA9", "\xE2\x82\xAC", "\xF0\x9F\x98\x80"}) {
    const std::string id = "anchor-" + ch + "1";
    const std::string problem = ProblemOf(id);
    EXPECT_TRUE(IsValidUtf8(problem)) << problem;
    EXPECT_THAT(problem, HasSubstr("'" + id + "' contains '" + ch + "'")) << problem;
  }
}

TEST(DeviceIdProblemTest, SixtyFourBytesOfMultiByteCharactersAreNotTooLong) {
  std::string id;
  for (int k = 0; k < 32; ++k) id += "\xC3\xA9";  // 64 bytes
  const std::string problem = ProblemOf(id);
  EXPECT_THAT(problem, HasSubstr("' contains '\xC3\xA9'")) << problem;
  EXPECT_THAT(problem, Not(HasSubstr("bytes"))) << problem;
}

TEST(DeviceIdProblemTest, TooLongIdIsNeverCutInsideACharacter) {
  // Cut at 64 bytes: "x" + 2-byte characters puts a character across bytes 63..64, and "a" +
  // 4-byte characters puts one across bytes 61..64.
  struct Case {
    std::string id, shown;
  } cases[] = {
      {"x" +
           [] {
             std::string s;
             for (int k = 0; k < 40; ++k) s += "\xC3\xA9";
             return s;
           }(),
       "x" +
           [] {
             std::string s;
             for (int k = 0; k < 31; ++k) s += "\xC3\xA9";
             return s;
           }()},
      {"a" +
           [] {
             std::string s;
             for (int k = 0; k < 20; ++k) s += "\xF0\x9F\x98\x80";
             return s;
           }(),
       "a" +
           [] {
             std::string s;
             for (int k = 0; k < 15; ++k) s += "\xF0\x9F\x98\x80";
             return s;
           }()},
      {[] {
         std::string s;
         for (int k = 0; k < 30; ++k) s += "\xE2\x82\xAC";
         return s;
       }(),
       [] {
         std::string s;
         for (int k = 0; k < 21; ++k) s += "\xE2\x82\xAC";  // 63 bytes
         return s;
       }()},
  };
  for (const Case& c : cases) {
    const std::string problem = ProblemOf(c.id);
    EXPECT_TRUE(IsValidUtf8(problem)) << Hex(problem);
    EXPECT_THAT(problem, HasSubstr("'" + c.shown + "...'")) << problem;
    EXPECT_THAT(problem, HasSubstr(std::to_string(c.id.size()) + " bytes")) << problem;
    EXPECT_THAT(problem, Not(HasSubstr("\\x"))) << "a character was cut: " << problem;
  }
}

TEST(DeviceIdProblemTest, ControlCharactersAreEscapedAndNamed) {
  struct Case {
    std::string id, named;
  } cases[] = {
      {"A\r0", "\\r"},
      {"A\n0", "\\n"},
      {"A\t0", "\\t"},
      {"A\x1B[2J", "\\u{1B}"},
      {std::string("A\0B", 3), "\\u{0}"},
      {"A\x7F", "\\u{7F}"},
      {"A\xC2\x85", "\\u{85}"},  // C1 NEL: two bytes, one character
      {"A\xFF"
       "B",
       "\\xFF"},
      {"A\xC0\x80", "\\xC0"},  // overlong: not a character, the first byte is named
      {"A B", " "},
      {"A/B", "/"},
  };
  for (const Case& c : cases) {
    const std::string problem = ProblemOf(c.id);
    EXPECT_TRUE(IsValidUtf8(problem)) << Hex(problem);
    EXPECT_FALSE(HasRawControl(problem)) << Hex(problem);
    EXPECT_THAT(problem, HasSubstr("' contains '" + c.named + "'")) << problem;
    EXPECT_THAT(problem, HasSubstr("'" + Printable(c.id) + "'")) << problem;
  }
}

TEST(DeviceIdProblemTest, TooLongIdWithControlsIsEscaped) {
  const std::string id = "\r\x1B" + std::string(70, 'a');
  const std::string problem = ProblemOf(id);
  EXPECT_TRUE(IsValidUtf8(problem));
  EXPECT_FALSE(HasRawControl(problem)) << Hex(problem);
  EXPECT_THAT(problem, HasSubstr("'\\r\\u{1B}aaaa"));
  EXPECT_THAT(problem, HasSubstr("72 bytes"));
}

// A byte that is not UTF-8 inside a too-long id is shown escaped; only a character cut at the
// 64-byte end is dropped (it once made the cut pop back past the bad byte, hiding it).
TEST(DeviceIdProblemTest, TooLongIdWithAnInvalidByteIsShownEscapedNotDropped) {
  const std::optional<std::string> leading = DeviceIdProblem("\xFF" + std::string(70, 'a'));
  ASSERT_TRUE(leading.has_value());
  EXPECT_THAT(*leading, HasSubstr("'\\xFF" + std::string(63, 'a') + "...'")) << *leading;

  const std::optional<std::string> inner =
      DeviceIdProblem(std::string(60, 'a') + "\xFF" + std::string(10, 'b'));
  ASSERT_TRUE(inner.has_value());
  EXPECT_THAT(*inner, HasSubstr("\\xFFbbb...'")) << *inner;
  EXPECT_TRUE(IsValidUtf8(*inner));
}

}  // namespace
}  // namespace uwb
