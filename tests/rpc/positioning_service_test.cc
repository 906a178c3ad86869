// Live positions through the real server: anchors registered, the site calibrated in situ and
// activated, tag exchanges ingested over gRPC; fixes are read back (latest, track, watch) and
// compared with the simulator's tag paths.
#include <algorithm>
#include <thread>

#include "client/calibration_request.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "tests/rpc/integrity_support.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

sim::SiteParams Site(int anchor_samples) {
  sim::SiteParams site;
  site.anchors = 8;
  site.tags = 2;
  site.three_d = true;
  site.anchor_samples_min = site.anchor_samples_max = anchor_samples;
  site.duration_s = 5;
  return site;
}

void Ingest(const client::Connection& c, const std::string& gateway,
            const std::vector<RangingSample>& samples) {
  client::GatewayOptions options;
  options.gateway_id = gateway;
  options.max_reconnects = 2;
  client::GatewayStream stream(c, options);
  for (const RangingSample& s : samples) ASSERT_TRUE(stream.Add(s).ok());
  ASSERT_TRUE(stream.Close().ok());
}

TEST(PositioningServiceTest, CalibratedSiteGivesCentimetreFixesThroughEveryRead) {
  test::TempDir dir("positioning");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  const client::Connection op = test::ConnectionTo(*server, test::kOperatorToken);
  const client::Connection gateway = test::ConnectionTo(*server, test::kGatewayToken);
  const client::Connection viewer = test::ConnectionTo(*server, test::kViewerToken);

  // The installation: anchors surveyed and calibrated in situ, then activated.
  const sim::Simulation survey = sim::SimulateSite(Site(100), {}, {}, 21);
  for (const sim::TruthDevice& d : survey.truth.devices) {
    if (!d.is_anchor) continue;
    Device device;
    device.id = d.id;
    device.role = DeviceRole::kAnchor;
    device.position = Position3{d.position_m->x(), d.position_m->y(), d.position_m->z()};
    ASSERT_TRUE(server->store().fleet().UpsertDevice(device).ok());
  }
  std::vector<RangingSample> anchor_samples;
  for (const RangingSample& s : survey.samples) {
    if (s.initiator[0] == 'A' && s.responder[0] == 'A') anchor_samples.push_back(s);
  }
  Ingest(gateway, "gw-survey", anchor_samples);
  auto calibration = v1::Calibration::NewStub(*client::MakeChannel(op));
  v1::StartCalibrationRequest start = *client::CalibrationRequestFromWords("best", "surveyed");
  v1::CalibrationJob job;
  {
    grpc::ClientContext context;
    test::ReadyCall(op, context);
    ASSERT_TRUE(calibration->StartCalibration(&context, start, &job).ok());
  }
  // Until the job has ended (the bound only ends a hang).
  const auto job_ended = [&] {
    grpc::ClientContext context;
    test::ReadyCall(op, context);
    v1::GetJobRequest get;
    get.set_job_id(job.job_id());
    EXPECT_TRUE(calibration->GetJob(&context, get, &job).ok());
    return job.status() == v1::JOB_STATUS_SUCCEEDED || job.status() == v1::JOB_STATUS_FAILED ||
           job.status() == v1::JOB_STATUS_CANCELLED;
  };
  ASSERT_TRUE(test::PollUntil(job_ended)) << "the job did not end: " << job.ShortDebugString();
  ASSERT_EQ(job.status(), v1::JOB_STATUS_SUCCEEDED) << job.error();
  {
    grpc::ClientContext context;
    test::ReadyCall(op, context);
    v1::ActivateCalibrationRequest activate;
    activate.set_job_id(job.job_id());
    v1::ActivateCalibrationResponse activated;
    ASSERT_TRUE(calibration->ActivateCalibration(&context, activate, &activated).ok());
  }

  // A viewer watches while the tags' exchanges arrive.
  auto positioning = v1::Positioning::NewStub(*client::MakeChannel(viewer));
  grpc::ClientContext watch_context;
  test::ReadyCall(viewer, watch_context);  // the deadline ends a hang (too few fixes), no timing
  v1::WatchPositionsRequest watch;
  watch.add_tag_ids("T1");
  auto watcher = positioning->WatchPositions(&watch_context, watch);
  // A watch sees the fixes after it started: once the server counts its stream slot, its cursor
  // is placed, so every fix of the walk below reaches it.
  ASSERT_TRUE(test::PollUntil([&] {
    return server->stream_limits().open(edge::Role::kViewer) == 1;
  })) << "the watch was never taken";
  const sim::Simulation walk = sim::SimulateSite(Site(0), {}, {}, 21);
  Ingest(gateway, "gw-tags", walk.samples);
  v1::TagPosition watched;
  int watched_count = 0;
  while (watched_count < 20 && watcher->Read(&watched)) {
    EXPECT_EQ(watched.tag_id(), "T1");
    ++watched_count;
  }
  watch_context.TryCancel();
  EXPECT_EQ(watched_count, 20);

  // The stream is acknowledged before the tracker has solved every round: wait for all of them
  // (the last by their epoch deadline), then for their storage, before the tracks are read.
  int64_t rounds = 0;  // one a tag every 100 ms of the walk
  for (const auto& [tag, path] : walk.truth.trajectories) {
    rounds += static_cast<int64_t>(path.size()) - 1;
  }
  const auto solved = [&] {
    const live::TrackerStats stats = server->tracker().stats();
    return stats.fixes + stats.epochs_skipped;  // each round ends as a fix or skipped
  };
  EXPECT_TRUE(test::PollUntil([&] { return solved() >= rounds; }))
      << solved() << " of " << rounds << " rounds solved";
  server->tracker().FlushStore();
  for (const char* tag : {"T0", "T1"}) {
    SCOPED_TRACE(tag);
    grpc::ClientContext context;
    test::ReadyCall(viewer, context);
    v1::GetTrackRequest request;
    request.set_tag_id(tag);
    v1::GetTrackResponse track;
    ASSERT_TRUE(positioning->GetTrack(&context, request, &track).ok());
    ASSERT_GT(track.positions_size(), 40);  // ~51 epochs at 10 Hz for 5 s
    std::vector<double> errors;
    int flagged = 0, excluded = 0;
    for (const v1::TagPosition& p : track.positions()) {
      EXPECT_EQ(p.calibration_job_id(), job.job_id());
      // Every range is either used or named as excluded; every fix says what its checks said
      // and how uncertain it is.
      EXPECT_EQ(p.anchors_used() + p.excluded_anchor_ids_size(), 8);
      EXPECT_NE(p.quality(), v1::FIX_QUALITY_UNSPECIFIED);
      if (p.quality() != v1::FIX_QUALITY_GOOD) ++flagged;
      excluded += p.excluded_anchor_ids_size();
      EXPECT_GT(p.horizontal_sigma_m(), 0);
      EXPECT_GT(p.vertical_sigma_m(), 0);
      const Eigen::Vector3d fix(p.position().x_m(), p.position().y_m(), p.position().z_m());
      errors.push_back((fix - *walk.truth.PositionAt(tag, p.time_ns())).norm());
    }
    std::sort(errors.begin(), errors.end());
    const double median = errors[errors.size() / 2];
    std::printf(
        "%s: %zu fixes, median 3D error %.3f m, p95 %.3f m; %d flagged, %d anchors "
        "excluded\n",
        tag, errors.size(), median, errors[errors.size() * 95 / 100], flagged, excluded);
    EXPECT_LT(median, 0.10);
  }
  grpc::ClientContext context;
  test::ReadyCall(viewer, context);
  v1::ListLatestResponse latest;
  ASSERT_TRUE(positioning->ListLatest(&context, {}, &latest).ok());
  ASSERT_EQ(latest.positions_size(), 2);
  EXPECT_EQ(latest.positions(0).tag_id(), "T0");
  grpc::ClientContext missing_context;
  test::ReadyCall(viewer, missing_context);
  v1::GetLatestRequest missing;
  missing.set_tag_id("T9");
  v1::TagPosition none;
  EXPECT_EQ(positioning->GetLatest(&missing_context, missing, &none).error_code(),
            grpc::StatusCode::NOT_FOUND);
}

}  // namespace
}  // namespace uwb
