// The calibration report through the wire and back: what the server sends is what uwbctl
// formats, field for field (the hand conversion it replaced dropped excluded pairs and counts).
#include "server/wire/calibration_convert.h"

#include <cmath>
#include <limits>

#include "gtest/gtest.h"
#include "server/core/antenna_delay.h"

namespace uwb::wire {
namespace {

calibration::CalibrationResult Sample() {
  calibration::CalibrationResult r;
  r.method = calibration::Method::kBest;
  r.devices = {{"A0", 32871.25, 514.4, 0.5},
               {"T0", 32890.0, 514.7, std::numeric_limits<double>::quiet_NaN()}};
  r.pairs = {{"A0", "T0", 2.0, 900, 154.1, 0.0012, 0.023, 0.0009, 0.021},
             {"A0", "T1", 3.0, 40, 154.2, -0.002, 0.03, std::nan(""), std::nan("")}};
  r.excluded_pairs = {{"A1", "T0", 7, "7 usable samples, fewer than min_samples_per_pair 20"}};
  r.samples_used = 940;
  r.invalid_samples = 3;
  r.unreferenced_samples = 11;
  r.iterations = 17;
  r.speed_of_light_mps = 299702547;
  r.verdict = {calibration::VerdictLevel::kSuspect, {"pair A0->T1: noisy"}};
  return r;
}

TEST(CalibrationConvertTest, ReportRoundTripsFieldForField) {
  const calibration::CalibrationResult sent = Sample();
  v1::CalibrationJob job;
  job.set_method(v1::CALIBRATION_METHOD_BEST);
  job.set_verdict(v1::CALIBRATION_VERDICT_SUSPECT);
  job.add_verdict_reasons("pair A0->T1: noisy");
  ReportToProto(sent, job.mutable_report());

  EXPECT_EQ(job.report().devices(0).tx_antenna_delay_ticks(), AntennaDelayRegister(32871.25));
  EXPECT_FALSE(job.report().devices(1).has_stderr_ticks());  // NaN: the method has none
  EXPECT_FALSE(job.report().pairs(1).has_median_error_after_m());

  calibration::CalibrationResult back = ReportFromProto(job);
  // NaN is not equal to itself: compare those fields as "absent" first.
  EXPECT_TRUE(std::isnan(back.pairs[1].median_error_after_m));
  EXPECT_TRUE(std::isnan(back.pairs[1].robust_std_after_m));
  calibration::CalibrationResult expected = sent;
  for (calibration::CalibrationResult* r : {&back, &expected}) {
    r->pairs[1].median_error_after_m = r->pairs[1].robust_std_after_m = 0;
  }
  EXPECT_EQ(back, expected);
}

TEST(CalibrationConvertTest, JobsWithoutAVerdictReadAsNotAssessed) {
  v1::CalibrationJob job;
  job.set_method(v1::CALIBRATION_METHOD_PAPER);
  const calibration::CalibrationResult r = ReportFromProto(job);
  EXPECT_EQ(r.method, calibration::Method::kPaper);
  EXPECT_EQ(r.verdict.level, calibration::VerdictLevel::kNotAssessed);
}

TEST(CalibrationConvertTest, JobRecordCarriesItsErrorCode) {
  calibration::CalibrationJob stored;
  stored.id = 4;
  stored.method = calibration::Method::kBest;
  stored.status = calibration::JobStatus::kFailed;
  stored.error = calibration::JobError(absl::FailedPreconditionError("pair graph is bipartite"));
  v1::CalibrationJob out;
  JobToProto(stored, &out);
  EXPECT_EQ(out.status(), v1::JOB_STATUS_FAILED);
  EXPECT_EQ(out.error_code(), static_cast<int32_t>(absl::StatusCode::kFailedPrecondition));
  EXPECT_EQ(out.error(), "pair graph is bipartite");
}

// The proto enum and the method table name the same methods, so a method added to one and not
// the other fails here rather than at a user's request.
TEST(CalibrationConvertTest, EveryMethodHasItsProtoValueAndBack) {
  for (const calibration::MethodInfo& info : calibration::MethodTable()) {
    const v1::CalibrationMethod proto = MethodToProto(info.method);
    EXPECT_NE(proto, v1::CALIBRATION_METHOD_UNSPECIFIED) << info.name;
    EXPECT_EQ(MethodFromProto(proto).value_or(calibration::Method::kNone), info.method)
        << info.name;
  }
  const google::protobuf::EnumDescriptor* values = v1::CalibrationMethod_descriptor();
  EXPECT_EQ(values->value_count(), static_cast<int>(calibration::MethodTable().size()) + 1);
  for (int k = 0; k < values->value_count(); ++k) {
    const auto number = static_cast<v1::CalibrationMethod>(values->value(k)->number());
    if (number == v1::CALIBRATION_METHOD_UNSPECIFIED) continue;
    EXPECT_TRUE(MethodFromProto(number).ok()) << values->value(k)->name();
  }
  const absl::Status unspecified = MethodFromProto(v1::CALIBRATION_METHOD_UNSPECIFIED).status();
  EXPECT_EQ(unspecified.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(unspecified.message().find("CALIBRATION_METHOD_BEST"), absl::string_view::npos)
      << unspecified.message();
}

TEST(CalibrationConvertTest, ReferenceRoundTrips) {
  calibration::ReferenceSources sources;
  sources.jig_distance_m = 2.5;
  sources.surveyed = true;
  sources.pairs = {{"A0", "A1", 4.25}, {"A1", "T0", 1.5}};
  v1::Reference proto;
  ReferenceToProto(sources, &proto);
  EXPECT_EQ(ReferenceFromProto(proto), sources);
  EXPECT_FALSE(ReferenceFromProto(v1::Reference()).jig_distance_m.has_value());
}

}  // namespace
}  // namespace uwb::wire
