// Issue 10 item 4 end to end: a simulated site's tag log without time_ns (so every sample gets
// the gateway client's time of sending: the whole log within milliseconds) streamed into a real
// in-process server over gRPC; the tracker groups the exchanges by each tag's own clock, so the
// stored track has one fix per ranging round, spaced and placed like the simulator's rounds.
#include <algorithm>

#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

TEST(LiveReplayTest, ALogWithoutTimesGivesOneFixPerRound) {
  test::TempDir dir("live-replay");
  auto server = test::StartServer(dir, test::WithTestTokens());
  ASSERT_NE(server, nullptr);
  sim::SiteParams site;
  site.anchors = 8;
  site.tags = 3;
  site.anchor_samples_min = site.anchor_samples_max = 0;
  site.duration_s = 3;  // 31 rounds per tag at 10 Hz
  const sim::Simulation walk = sim::SimulateSite(site, {}, {}, 4);
  for (const sim::TruthDevice& d : walk.truth.devices) {
    if (!d.is_anchor) continue;
    Device device;
    device.id = d.id;
    device.role = DeviceRole::kAnchor;
    device.position = Position3{d.position_m->x(), d.position_m->y(), d.position_m->z()};
    ASSERT_TRUE(server->store().fleet().UpsertDevice(device).ok());
  }
  server->tracker().Invalidate();  // as the Fleet service does after a change
  const size_t rounds = walk.truth.trajectories.at("T0").size() - 1;
  ASSERT_EQ(rounds, 31u);
  {
    client::GatewayOptions options;
    options.gateway_id = "gw-replay";
    options.max_reconnects = 2;
    client::GatewayStream stream(test::ConnectionTo(*server, test::kGatewayToken), options);
    for (RangingSample s : walk.samples) {
      s.time_ns.reset();
      s.seq.reset();
      ASSERT_TRUE(stream.Add(s).ok());
    }
    ASSERT_TRUE(stream.Close().ok());
  }
  live::PositionTracker& tracker = server->tracker();
  for (int k = 0; k < 300 && tracker.stats().fixes < static_cast<int64_t>(3 * rounds); ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  tracker.FlushStore();
  EXPECT_EQ(tracker.stats().samples_late, 0);
  for (const char* tag : {"T0", "T1", "T2"}) {
    SCOPED_TRACE(tag);
    auto track = server->store().positions().Track(tag);
    ASSERT_TRUE(track.ok()) << track.status();
    ASSERT_EQ(track->size(), rounds) << "one fix per round (before: 1 for the whole log)";
    // Fix k is round k: its time after the first is the round's, and it lies on the tag's path.
    const auto& truth = walk.truth.trajectories.at(tag);
    std::vector<double> errors;
    for (size_t k = 0; k < rounds; ++k) {
      const int64_t since_first = (*track)[k].time_ns - (*track)[0].time_ns;
      EXPECT_NEAR(static_cast<double>(since_first),
                  static_cast<double>(truth[k].time_ns - truth[0].time_ns), 2e6)
          << "round " << k;
      const Eigen::Vector3d fix((*track)[k].x_m, (*track)[k].y_m, (*track)[k].z_m);
      errors.push_back((fix - truth[k].position_m).norm());
    }
    std::sort(errors.begin(), errors.end());
    EXPECT_LT(errors[errors.size() / 2], 0.15) << "median error against the round's true place";
  }
  // The tracker's counters as a dashboard reads them.
  const client::Connection viewer = test::ConnectionTo(*server, test::kViewerToken);
  auto positioning = v1::Positioning::NewStub(*client::MakeChannel(viewer));
  grpc::ClientContext context;
  client::AttachToken(viewer, context);
  v1::ListLatestResponse latest;
  ASSERT_TRUE(positioning->ListLatest(&context, {}, &latest).ok());
  EXPECT_EQ(latest.positions_size(), 3);
  EXPECT_EQ(latest.stats().samples_offered(), static_cast<int64_t>(walk.samples.size()));
  EXPECT_EQ(latest.stats().samples_dropped(), 0);
  EXPECT_EQ(latest.stats().samples_late(), 0);
  EXPECT_EQ(latest.stats().fixes(), static_cast<int64_t>(3 * rounds));
  EXPECT_EQ(latest.stats().fixes_stored(), static_cast<int64_t>(3 * rounds));
  EXPECT_EQ(latest.stats().fixes_not_stored(), 0);
  EXPECT_EQ(latest.stats().tags(), 3);
}

}  // namespace
}  // namespace uwb
