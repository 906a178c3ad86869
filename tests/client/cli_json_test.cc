#include "client/cli_json.h"

#include "gtest/gtest.h"
#include "uwb/v1/calibration.pb.h"
#include "uwb/v1/fleet.pb.h"
#include "uwb/v1/positioning.pb.h"

namespace uwb::client {
namespace {

TEST(CliJsonTest, OneLineWithProtoNamesCliEnumsAndInt64AsStrings) {
  v1::Device d;
  d.set_id("A0");
  d.set_role(v1::DEVICE_ROLE_ANCHOR);
  d.set_delay_ticks(32880.5);
  d.set_created_ns(1765612800123456789);
  (*d.mutable_metadata())["room"] = "lab \"2\"";
  const std::string json = ToCliJson(d);
  EXPECT_EQ(json,
            R"({"id":"A0","role":"anchor","delay_ticks":32880.5,"metadata":{"room":"lab \"2\""},)"
            R"("created_ns":"1765612800123456789","updated_ns":"0"})");
  v1::Device back;
  ASSERT_TRUE(FromCliJson(json, &back).ok());
  EXPECT_EQ(back.SerializeAsString(), d.SerializeAsString());
}

TEST(CliJsonTest, UnsetOptionalAndMessageFieldsAreLeftOutScalarsPrinted) {
  v1::Device d;
  d.set_id("T0");
  const std::string json = ToCliJson(d);
  EXPECT_EQ(json.find("delay_ticks"), std::string::npos) << json;
  EXPECT_EQ(json.find("position"), std::string::npos) << json;
  EXPECT_NE(json.find(R"("role":"unspecified")"), std::string::npos) << json;
}

TEST(CliJsonTest, ParametersAreAnObjectBothWays) {
  v1::CalibrationJob job;
  job.set_job_id(7);
  job.set_status(v1::JOB_STATUS_SUCCEEDED);
  job.set_verdict(v1::CALIBRATION_VERDICT_SUSPECT);
  job.set_parameters(R"({"method":"best","reference":"jig:2"})");
  const std::string json = ToCliJson(job);
  EXPECT_NE(json.find(R"("parameters":{"method":"best","reference":"jig:2"})"), std::string::npos)
      << json;
  EXPECT_NE(json.find(R"("status":"succeeded")"), std::string::npos);
  EXPECT_NE(json.find(R"("verdict":"suspect")"), std::string::npos);
  v1::CalibrationJob back;
  ASSERT_TRUE(FromCliJson(json, &back).ok());
  EXPECT_EQ(back.status(), v1::JOB_STATUS_SUCCEEDED);
  EXPECT_EQ(back.verdict(), v1::CALIBRATION_VERDICT_SUSPECT);
  EXPECT_NE(back.parameters().find("jig:2"), std::string::npos);
  // A parameters string that is not JSON stays a string.
  job.set_parameters("not json");
  EXPECT_NE(ToCliJson(job).find(R"("parameters":"not json")"), std::string::npos);
}

TEST(CliJsonTest, ReadsProtobufsOwnJsonAndRepeatedEnums) {
  v1::GetTrackResponse track;
  ASSERT_TRUE(FromCliJson(R"({"positions":[{"tagId":"T0","quality":"FIX_QUALITY_OUTSIDE_SITE"},)"
                          R"({"tag_id":"T1","quality":"outside_site","unknown":1}]})",
                          &track)
                  .ok());
  ASSERT_EQ(track.positions_size(), 2);
  EXPECT_EQ(track.positions(0).tag_id(), "T0");
  EXPECT_EQ(track.positions(0).quality(), v1::FIX_QUALITY_OUTSIDE_SITE);
  EXPECT_EQ(track.positions(1).quality(), v1::FIX_QUALITY_OUTSIDE_SITE);
  EXPECT_FALSE(FromCliJson("[1,2]", &track).ok());
  EXPECT_FALSE(FromCliJson(R"({"positions":"x"})", &track).ok());
}

TEST(CliJsonTest, EnumWordsAndParsingAcceptBothForms) {
  const auto* roles = v1::DeviceRole_descriptor();
  EXPECT_EQ(CliEnumWord(*roles->FindValueByNumber(v1::DEVICE_ROLE_TAG)), "tag");
  EXPECT_EQ(ParseCliEnum(*roles, "anchor")->number(), v1::DEVICE_ROLE_ANCHOR);
  EXPECT_EQ(ParseCliEnum(*roles, "DEVICE_ROLE_ANCHOR")->number(), v1::DEVICE_ROLE_ANCHOR);
  EXPECT_EQ(ParseCliEnum(*roles, "beacon"), nullptr);
}

TEST(CliJsonTest, DoublesRoundTripAndNonFiniteAreStrings) {
  v1::PairDistance p;
  p.set_distance_m(0.1 + 0.2);
  v1::PairDistance back;
  ASSERT_TRUE(FromCliJson(ToCliJson(p), &back).ok());
  EXPECT_EQ(back.distance_m(), p.distance_m());
  p.set_distance_m(std::numeric_limits<double>::quiet_NaN());
  EXPECT_NE(ToCliJson(p).find(R"("distance_m":"NaN")"), std::string::npos);
}

}  // namespace
}  // namespace uwb::client
