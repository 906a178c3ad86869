// Issue 10 item 5 through the real server: with --tracking-filter (ServerConfig::positioning
// .tracking_filter) every fix of a simulated walk, streamed over gRPC, carries the filter's
// estimate beside the raw fix — on WatchPositions, in the stored track (GetTrack) — and the
// estimate is nearer the truth than the raw fixes; without the flag no fix carries one.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <thread>

#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

// A 2D site (6 anchors over 20 x 15 m), 4 tags walking at 1 m/s for 8 s, line of sight.
sim::Simulation Walk() {
  sim::SiteParams site;
  site.anchors = 6;
  site.tags = 4;
  site.anchor_samples_min = site.anchor_samples_max = 0;
  site.duration_s = 8;
  site.tag_speed_mps = 1.0;
  return sim::SimulateSite(site, {}, {}, 21);
}

// Streams the walk into a server started with `tracking_filter` and returns every tag's
// stored track, read over gRPC after each fix was also seen by a watcher (`watched`).
std::map<std::string, std::vector<v1::TagPosition>> StreamAndRead(
    const sim::Simulation& walk, bool tracking_filter, std::vector<v1::TagPosition>* watched) {
  test::TempDir dir(tracking_filter ? "tracking-on" : "tracking-off");
  ServerConfig config = test::WithTestTokens();
  config.positioning.tracking_filter = tracking_filter;
  // Rounds here close when complete; a long deadline keeps a slow run (ASan, a loaded machine)
  // from closing one before its last range arrives, which this test is not about.
  config.positioning.epoch_deadline = std::chrono::seconds(1);
  auto server = test::StartServer(dir, config);
  EXPECT_NE(server, nullptr);
  for (const sim::TruthDevice& d : walk.truth.devices) {
    Device device;
    device.id = d.id;
    device.role = d.is_anchor ? DeviceRole::kAnchor : DeviceRole::kTag;
    device.antenna_delay_ticks = d.delay_ticks;  // as if calibrated
    if (d.position_m) {
      device.position = Position3{d.position_m->x(), d.position_m->y(), d.position_m->z()};
    }
    EXPECT_TRUE(server->store().fleet().UpsertDevice(device).ok());
  }
  server->tracker().Invalidate();
  const client::Connection viewer = test::ConnectionTo(*server, test::kViewerToken);
  auto positioning = v1::Positioning::NewStub(*client::MakeChannel(viewer));
  grpc::ClientContext watch_context;
  client::AttachToken(viewer, watch_context);
  // Bounds the watch below if it saw fewer fixes than expected (the test then fails, not hangs).
  watch_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  auto watch = positioning->WatchPositions(&watch_context, {});
  // The watch places its cursor before it takes its stream slot: once the slot is held it sees
  // every later fix, so the walk is streamed only then (the 60 s only end a hang).
  const auto started = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (server->stream_limits().open(edge::Role::kViewer) < 1 &&
         std::chrono::steady_clock::now() < started) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_EQ(server->stream_limits().open(edge::Role::kViewer), 1) << "the watch never started";
  {
    client::GatewayOptions options;
    options.gateway_id = "gw-walk";
    client::GatewayStream stream(test::ConnectionTo(*server, test::kGatewayToken), options);
    for (const RangingSample& s : walk.samples) EXPECT_TRUE(stream.Add(s).ok());
    EXPECT_TRUE(stream.Close().ok());
  }
  const int64_t rounds = 4 * static_cast<int64_t>(walk.truth.trajectories.at("T0").size() - 1);
  v1::TagPosition p;
  while (static_cast<int64_t>(watched->size()) < rounds - 4 && watch->Read(&p)) {
    watched->push_back(p);
  }
  watch_context.TryCancel();
  // The stream is acknowledged before the tracker has solved every round: wait for all of them
  // (the last by its deadline) to be stored before the track is read. Storage is waited on
  // itself: a fix is counted in `fixes` just before it is queued for the history, so FlushStore
  // right after the count could return without the last of them. (60 s only end a hang.)
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  const auto all_stored = [&] {
    const live::TrackerStats s = server->tracker().stats();
    return s.fixes >= rounds && s.fixes_stored + s.fixes_not_stored >= s.fixes;
  };
  while (!all_stored() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(all_stored()) << "fixes " << server->tracker().stats().fixes << " of " << rounds
                            << ", stored " << server->tracker().stats().fixes_stored;
  std::map<std::string, std::vector<v1::TagPosition>> tracks;
  for (const auto& [tag, path] : walk.truth.trajectories) {
    grpc::ClientContext context;
    client::AttachToken(viewer, context);
    v1::GetTrackRequest request;
    request.set_tag_id(tag);
    v1::GetTrackResponse track;
    EXPECT_TRUE(positioning->GetTrack(&context, request, &track).ok());
    tracks[tag].assign(track.positions().begin(), track.positions().end());
  }
  return tracks;
}

TEST(TrackingLiveTest, EveryFixCarriesTheFilteredEstimateNearerTheTruthThanTheRawFix) {
  const sim::Simulation walk = Walk();
  std::vector<v1::TagPosition> watched;
  const auto tracks = StreamAndRead(walk, /*tracking_filter=*/true, &watched);
  ASSERT_FALSE(watched.empty());
  for (const v1::TagPosition& p : watched) EXPECT_TRUE(p.has_tracked()) << p.tag_id();
  double raw_sq = 0, filtered_sq = 0;
  int n = 0;
  for (const auto& [tag, track] : tracks) {
    SCOPED_TRACE(tag);
    ASSERT_GE(track.size(), 70u);  // 81 rounds
    ASSERT_TRUE(track.front().has_tracked());
    EXPECT_EQ(track.front().tracked().state(), v1::TRACK_STATE_RESTARTED) << "starts the track";
    for (size_t k = 0; k < track.size(); ++k) {
      const v1::TagPosition& p = track[k];
      ASSERT_TRUE(p.has_tracked()) << "fix " << k;
      const v1::TrackedPosition& t = p.tracked();
      EXPECT_GT(t.horizontal_sigma_m(), 0);
      EXPECT_LT(t.horizontal_sigma_m(), 0.05);
      EXPECT_LE(std::hypot(t.vx_mps(), t.vy_mps()), 3) << "a 1 m/s walk";
      if (k > 0) {
        EXPECT_NE(t.state(), v1::TRACK_STATE_RESTARTED) << "fix " << k;
      }
      if (k < 10) continue;  // the filter's first second: it learns the velocity
      const Eigen::Vector3d at = *walk.truth.PositionAt(tag, p.time_ns());
      raw_sq += std::pow(p.position().x_m() - at.x(), 2) + std::pow(p.position().y_m() - at.y(), 2);
      filtered_sq +=
          std::pow(t.position().x_m() - at.x(), 2) + std::pow(t.position().y_m() - at.y(), 2);
      ++n;
    }
  }
  ASSERT_GT(n, 200);
  const double raw_rmse = std::sqrt(raw_sq / n), filtered_rmse = std::sqrt(filtered_sq / n);
  std::printf("%d fixes: raw RMSE %.2f cm, filtered %.2f cm\n", n, raw_rmse * 100,
              filtered_rmse * 100);
  EXPECT_LT(raw_rmse, 0.05);
  EXPECT_LT(filtered_rmse, 0.95 * raw_rmse) << "raw " << raw_rmse << " m";
}

TEST(TrackingLiveTest, WithoutTheFlagNoFixCarriesAnEstimate) {
  std::vector<v1::TagPosition> watched;
  const auto tracks = StreamAndRead(Walk(), /*tracking_filter=*/false, &watched);
  ASSERT_FALSE(watched.empty());
  for (const v1::TagPosition& p : watched) EXPECT_FALSE(p.has_tracked());
  for (const auto& [tag, track] : tracks) {
    ASSERT_FALSE(track.empty()) << tag;
    for (const v1::TagPosition& p : track) EXPECT_FALSE(p.has_tracked()) << tag;
  }
}

}  // namespace
}  // namespace uwb
