// Reference: parsing jig / surveyed / pairs specs, precedence when mixed, CSV errors.
#include "server/core/calibration/reference.h"

#include <cstdio>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/core/printable.h"

namespace uwb::calibration {
namespace {

using ::testing::HasSubstr;

TEST(ReferenceTest, JigGivesEveryPairOneDistance) {
  absl::StatusOr<Reference> ref = Reference::Parse("jig:2");
  ASSERT_TRUE(ref.ok()) << ref.status();
  EXPECT_EQ(ref->DistanceM("A0", "T0"), 2.0);
  EXPECT_EQ(ref->DistanceM("x", "y"), 2.0);
}

TEST(ReferenceTest, SurveyedUsesPositionsAndKnowsNothingElse) {
  const DevicePositions positions = {{"A0", {0, 0, 0}}, {"A1", {3, 4, 0}}};
  absl::StatusOr<Reference> ref = Reference::Parse("surveyed", positions);
  ASSERT_TRUE(ref.ok()) << ref.status();
  EXPECT_DOUBLE_EQ(*ref->DistanceM("A1", "A0"), 5.0);
  EXPECT_FALSE(ref->DistanceM("A0", "T0").has_value());
}

TEST(ReferenceTest, MixedSourcesMostSpecificWins) {
  const DevicePositions positions = {{"A0", {0, 0, 0}}, {"A1", {3, 4, 0}}};
  Reference ref = *Reference::Parse("jig:1.5,surveyed", positions);
  ASSERT_TRUE(ref.AddPairsCsv("a,b,distance_m\nA1,A0,5.25\nA0,T0,2\n", "extra").ok());
  EXPECT_DOUBLE_EQ(*ref.DistanceM("A0", "A1"), 5.25);  // pairs > surveyed
  EXPECT_DOUBLE_EQ(*ref.DistanceM("T0", "A0"), 2.0);   // pairs > jig
  EXPECT_DOUBLE_EQ(*ref.DistanceM("T0", "T1"), 1.5);   // jig for the rest
  EXPECT_EQ(ref.Describe(), "jig 1.5 m + 2 surveyed positions + 2 explicit pairs");
}

TEST(ReferenceTest, PairsCsvColumnsInAnyOrderWithQuotesAndComments) {
  Reference ref;
  ASSERT_TRUE(
      ref.AddPairsCsv("# surveyed 2026-01\ndistance_m,note,b,a\n\"3.5\",x,B,A\n\n", "f").ok());
  EXPECT_DOUBLE_EQ(*ref.DistanceM("A", "B"), 3.5);
}

TEST(ReferenceTest, PairsCsvErrorsNameTheLineAndTheValue) {
  Reference ref;
  absl::Status s = ref.AddPairsCsv("a,b,distance_m\nA,B,2\nA,C,two\n", "ref.csv");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("ref.csv line 3: distance_m = 'two'"));
  s = ref.AddPairsCsv("a,b,distance_m\nA,B,-1\n", "ref.csv");
  EXPECT_THAT(std::string(s.message()), HasSubstr("line 2: distance_m = '-1'"));
  s = ref.AddPairsCsv("A,B,2\n", "ref.csv");
  EXPECT_THAT(std::string(s.message()), HasSubstr("line 1: header"));
  s = ref.AddPairsCsv("a,b,distance_m\nA,B,2\nB,A,3\n", "ref.csv");
  EXPECT_THAT(std::string(s.message()), HasSubstr("line 3: pair B,A = 3 m contradicts line 2"));
  s = ref.AddPairsCsv("a,b,distance_m\nA,A,3\n", "ref.csv");
  EXPECT_THAT(std::string(s.message()), HasSubstr("two distinct device ids"));
  s = ref.AddPairsCsv("a,b,distance_m\nA,B\n", "ref.csv");
  EXPECT_THAT(std::string(s.message()), HasSubstr("line 2: 2 fields; the header has 3"));
  EXPECT_FALSE(ref.DistanceM("A", "B").has_value()) << "a failed file must add nothing";
}

// Found by tests/fuzz/reference_fuzz: a pairs file with distance 0 was accepted.
TEST(ReferenceTest, DistancesArePositiveDecimalMetresUpTo1000) {
  for (const char* d : {"0", "0.0", "-1", "1001", "0x10", "1e1", "inf", "nan", " "}) {
    Reference ref;
    const absl::Status s = ref.AddPairsCsv(absl::StrCat("a,b,distance_m\nA,B,", d, "\n"), "r.csv");
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << d;
    EXPECT_FALSE(Reference::Parse(absl::StrCat("jig:", d)).ok()) << d;
  }
  Reference ref;
  EXPECT_TRUE(ref.AddPairsCsv("a,b,distance_m\nA,B,1000\nA,C,0.05\n", "r.csv").ok());
}

TEST(ReferenceTest, SpecErrors) {
  EXPECT_EQ(Reference::Parse("jig:far").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Reference::Parse("laser").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Reference::Parse("").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(Reference::Parse("surveyed").status().message()), HasSubstr("positions"));
  // The engine reads no files: uwbctl reads a pairs file and passes its text to AddPairsCsv.
  const absl::Status file = Reference::Parse("pairs:/etc/hostname").status();
  EXPECT_EQ(file.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(file.message()), HasSubstr("read by the client"));
}

// Found by tests/fuzz/reference_fuzz: a header with a byte that is not UTF-8 was echoed raw into
// the error, which a proto3 status message or a JSON error cannot carry.
TEST(ReferenceTest, ErrorsEchoOnlyValidUtf8) {
  Reference ref;
  const absl::Status header = ref.AddPairsCsv("\xff\n/", "ref\xfe.csv");
  EXPECT_TRUE(IsValidUtf8(std::string(header.message()))) << header.message();
  EXPECT_THAT(std::string(header.message()), HasSubstr("\\xFF"));
  const absl::Status ids = ref.AddPairsCsv("a,b,distance_m\nA\xc3,B,1\nA\xc3,B,2\n", "r.csv");
  EXPECT_TRUE(IsValidUtf8(std::string(ids.message()))) << ids.message();
  for (const char* spec : {"jig:\xff",
                           "las\xe2\x82"
                           "er",
                           "jig:1,\x80"}) {
    const absl::Status s = Reference::Parse(spec).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << spec;
    EXPECT_TRUE(IsValidUtf8(std::string(s.message()))) << s.message();
  }
}

// Pairs CSV is read with the project's one CSV splitter: a quoted note with a comma is one field
// (splitting on every comma made it two, and the line was refused), and CRLF endings pass.
TEST(ReferenceTest, PairsCsvQuotedFieldsAndCrlf) {
  Reference ref;
  const absl::Status s = ref.AddPairsCsv(
      "a,b,distance_m,note\r\n\"A0\",A1,4.25,\"north wall, left\"\r\nA1,A2,1.5,\"say "
      "\"\"hi\"\"\"\r\n",
      "pairs.csv");
  ASSERT_TRUE(s.ok()) << s;
  EXPECT_DOUBLE_EQ(*ref.DistanceM("A1", "A0"), 4.25);
  EXPECT_DOUBLE_EQ(*ref.DistanceM("A2", "A1"), 1.5);
  EXPECT_FALSE(ref.DistanceM("A0", "A2").has_value());
  const absl::Status open = ref.AddPairsCsv("a,b,distance_m\nA0,\"A1,2\n", "bad.csv");
  EXPECT_EQ(open.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(open.message()), HasSubstr("bad.csv line 2"));
}

}  // namespace
}  // namespace uwb::calibration
