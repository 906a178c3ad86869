#include "client/fleet_file.h"

#include <filesystem>
#include <fstream>

#include "gtest/gtest.h"
#include "server/core/printable.h"

namespace uwb {
namespace {

std::string Temp(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

TEST(FleetFileTest, RoundTripWithAndWithoutPositions) {
  const std::vector<FleetEntry> entries = {
      {"A0", "anchor", std::array<double, 3>{0, 0, 2.7}, 32880.5},
      {"A1", "anchor", std::array<double, 3>{20.25, -3, 0}, std::nullopt},
      {"T0", "tag", std::nullopt, std::nullopt}};
  const std::string path = ::testing::TempDir() + "/fleet_round_trip.csv";
  ASSERT_TRUE(WriteFleetFile(path, entries).ok());
  absl::StatusOr<std::vector<FleetEntry>> back = ReadFleetFile(path);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, entries);
  std::filesystem::remove(path);
}

// Six significant digits (the default of a stream or StrCat) would move a surveyed anchor by
// 0.2 mm here and write a tiny delay as 1e-07, which the delay column refuses (found by fuzzing).
TEST(FleetFileTest, RoundTripKeepsEveryDigit) {
  const std::vector<FleetEntry> entries = {
      {"A0", "anchor", std::array<double, 3>{12.3456789, -0.1, 1e-9}, 32880.123456},
      {"A1", "anchor", std::array<double, 3>{123456.789, 0, 1e12}, 1e-7}};
  const std::string path = ::testing::TempDir() + "/fleet_every_digit.csv";
  ASSERT_TRUE(WriteFleetFile(path, entries).ok());
  absl::StatusOr<std::vector<FleetEntry>> back = ReadFleetFile(path);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, entries);
  std::filesystem::remove(path);
}

TEST(FleetFileTest, DelayColumnIsOptionalAndEmptyMeansNotStated) {
  absl::StatusOr<std::vector<FleetEntry>> got = ReadFleetFile(
      Temp("fleet_delay.csv",
           "id,role,x_m,y_m,z_m,delay_ticks\nA0,anchor,1,2,3,32880\nA1,anchor,,,,\n"));
  ASSERT_TRUE(got.ok()) << got.status();
  ASSERT_EQ(got->size(), 2u);
  EXPECT_EQ((*got)[0].delay_ticks, 32880);
  EXPECT_FALSE((*got)[1].delay_ticks.has_value());
  EXPECT_FALSE((*got)[1].position_m.has_value());
}

TEST(FleetFileTest, ColumnsInAnyOrderAndTwoDimensionalSites) {
  absl::StatusOr<std::vector<FleetEntry>> got =
      ReadFleetFile(Temp("fleet_2d.csv", "y_m,x_m,role,id\n4,3,anchor,A9\n,,tag,T1\n"));
  ASSERT_TRUE(got.ok()) << got.status();
  ASSERT_EQ(got->size(), 2u);
  EXPECT_EQ((*got)[0].position_m, (std::array<double, 3>{3, 4, 0}));
  EXPECT_FALSE((*got)[1].position_m.has_value());
}

// Found by tests/fuzz/fleet_file_fuzz: a field with a byte that is not UTF-8 was echoed raw.
TEST(FleetFileTest, ErrorsEchoFieldsAsValidUtf8) {
  for (const char* text : {"id,role,x_m,y_m\nA0,anchor,\xff,0\n", "id,role\nA0,anc\xc3\n",
                           "id,role,delay_ticks\nA0,anchor,1\xfe\n"}) {
    absl::StatusOr<std::vector<FleetEntry>> read = ReadFleetFile(Temp("fleet_utf8.csv", text));
    ASSERT_FALSE(read.ok()) << text;
    const std::string message(read.status().message());
    EXPECT_TRUE(IsValidUtf8(message)) << message;
    EXPECT_NE(message.find("\\x"), std::string::npos) << message;
  }
}

TEST(FleetFileTest, BadLinesNameTheLine) {
  const struct {
    const char* text;
    const char* expected;
  } cases[] = {
      {"id,role\nA0,beacon\n", "line 2: role = 'beacon' is not accepted"},
      {"id,role\n,tag\n", "line 2: id '' has 0 bytes"},  // found by tests/fuzz/fleet_file_fuzz
      {"id,role\nT 1,tag\n", "line 2: id 'T 1' contains ' '"},
      {"id,role,x_m,y_m\nA0,anchor,1,east\n", "line 2: y_m = 'east' is not accepted"},
      {"id,role\nA0\n", "line 2: 1 fields, but the header has 2"},
      {"name,kind\n", "line 1: the header must name at least the columns id and role"},
      {"id,role,delay_ticks\nA0,anchor,0x10\n", "line 2: delay_ticks = '0x10' is not accepted"},
      {"id,role,delay_ticks\nA0,anchor,-5\n", "line 2: delay_ticks = '-5' is not accepted"},
  };
  for (const auto& c : cases) {
    absl::StatusOr<std::vector<FleetEntry>> got = ReadFleetFile(Temp("fleet_bad.csv", c.text));
    ASSERT_FALSE(got.ok()) << c.text;
    EXPECT_NE(got.status().message().find(c.expected), std::string::npos) << got.status();
  }
}

}  // namespace
}  // namespace uwb
