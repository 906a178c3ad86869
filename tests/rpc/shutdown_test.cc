// SIGTERM as `docker stop` sends it: the real uwb-server binary with clients still attached (an
// idle channel, an open ingest stream, a position watcher, a job watcher) must exit 0 well
// inside Docker's 10 s grace, and every acknowledged sample must be in the database afterwards.
#include <signal.h>

#include <atomic>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/calibration_request.h"
#include "client/connection.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

using std::chrono::milliseconds;
using std::chrono::seconds;

// Docker's default grace before SIGKILL. The target is about 2 s; asserted loosely because the
// machine is shared, and the measured time is printed.
constexpr auto kDockerGrace = seconds(10);

// A channel with a connection to the server, once it answers a health check (within 60 s: a
// start under a sanitizer on a loaded machine can take a while). A check that fails anyway (a
// connection made while the process is still starting was seen to break under load) is tried
// again on a new channel.
std::shared_ptr<grpc::Channel> ConnectedChannel(int port) {
  client::Connection c;
  c.server = absl::StrCat("127.0.0.1:", port);
  const auto until = std::chrono::system_clock::now() + seconds(60);
  grpc::Status status;
  do {
    std::shared_ptr<grpc::Channel> channel = *client::MakeChannel(c);
    auto stub = grpc::health::v1::Health::NewStub(channel);
    grpc::ClientContext context;
    context.set_wait_for_ready(true);
    context.set_deadline(until);
    grpc::health::v1::HealthCheckResponse response;
    status = stub->Check(&context, {}, &response);
    if (status.ok()) return channel;
    std::this_thread::sleep_for(milliseconds(50));
  } while (std::chrono::system_clock::now() < until);
  ADD_FAILURE() << "no health answer on port " << port << ": " << status.error_message();
  return *client::MakeChannel(c);
}

// SIGTERM and wait; the exit code and how long the process took to exit.
std::pair<int, milliseconds> StopTimed(test::ServerProcess& server) {
  const auto start = std::chrono::steady_clock::now();
  const int code = server.Stop(SIGTERM);
  return {code, std::chrono::duration_cast<milliseconds>(std::chrono::steady_clock::now() - start)};
}

int64_t StoredSamples(const std::string& db) {
  storage::StoreOptions options;
  options.path = db;
  auto store = storage::Store::Open(options);
  EXPECT_TRUE(store.ok()) << store.status();
  if (!store.ok()) return -1;
  auto stored = (*store)->samples().ReadSamples({});
  return stored.ok() ? static_cast<int64_t>(stored->size()) : -1;
}

class ShutdownTest : public ::testing::Test {
 protected:
  ShutdownTest()
      : dir_("shutdown"),
        db_((dir_.path() / "uwb.db").string()),
        port_(test::FreeLoopbackPort()),
        // Debug: the log says when a position watch has started (a test waits for that).
        server_({"--listen", absl::StrCat("127.0.0.1:", port_), "--db", db_, "--insecure-no-auth",
                 "--log-level", "debug"},
                dir_.path() / "server.log") {}

  test::TempDir dir_;
  std::string db_;
  int port_;
  test::ServerProcess server_;
};

TEST_F(ShutdownTest, IdleChannelDoesNotHoldTheServer) {
  std::shared_ptr<grpc::Channel> idle = ConnectedChannel(port_);
  const auto [code, took] = StopTimed(server_);
  std::printf("SIGTERM with an idle channel: exit %d after %lld ms\n", code,
              static_cast<long long>(took.count()));
  EXPECT_EQ(code, 0) << server_.Log();
  EXPECT_LT(took, kDockerGrace) << server_.Log();
}

TEST_F(ShutdownTest, OpenIngestStreamDoesNotHoldTheServerAndAckedSamplesAreStored) {
  std::shared_ptr<grpc::Channel> idle = ConnectedChannel(port_);
  client::Connection connection;
  connection.server = absl::StrCat("127.0.0.1:", port_);
  client::GatewayOptions options;
  options.gateway_id = "gw-shutdown";
  options.batch_size = 100;
  options.max_reconnects = 0;
  auto stream = std::make_unique<client::GatewayStream>(connection, options);
  const std::vector<RangingSample> samples =
      sim::SimulateJig({.devices = 3, .distance_m = 2, .samples_per_pair = 300}, {}, {}, 5).samples;
  for (const RangingSample& s : samples) ASSERT_TRUE(stream->Add(s).ok());
  ASSERT_TRUE(stream->Flush().ok());  // acked; the stream stays open and idle
  const int64_t acked = stream->totals().samples_acked;

  const auto [code, took] = StopTimed(server_);
  std::printf("SIGTERM with an open, idle ingest stream: exit %d after %lld ms\n", code,
              static_cast<long long>(took.count()));
  EXPECT_EQ(code, 0) << server_.Log();
  EXPECT_LT(took, kDockerGrace) << server_.Log();
  stream.reset();
  EXPECT_EQ(StoredSamples(db_), acked);
  EXPECT_EQ(acked, static_cast<int64_t>(samples.size()));
}

TEST_F(ShutdownTest, PositionAndJobWatchersAreToldToGoAway) {
  std::shared_ptr<grpc::Channel> channel = ConnectedChannel(port_);
  auto positions = v1::Positioning::NewStub(channel);
  auto calibration = v1::Calibration::NewStub(channel);

  // Jobs that run for a while: the paper method on a jig with many samples per pair.
  client::Connection connection;
  connection.server = absl::StrCat("127.0.0.1:", port_);
  {
    client::GatewayOptions options;
    options.gateway_id = "jig";
    client::GatewayStream stream(connection, options);
    for (const RangingSample& s :
         sim::SimulateJig({.devices = 8, .distance_m = 2, .samples_per_pair = 1500}, {}, {}, 3)
             .samples) {
      ASSERT_TRUE(stream.Add(s).ok());
    }
    ASSERT_TRUE(stream.Close().ok());
  }
  v1::StartCalibrationRequest start = *client::CalibrationRequestFromWords("paper", "jig:2");
  // One worker: the watched job, the last of these, waits behind all the others. The server
  // binary has no hook to hold its worker, so this is work enough that the queue cannot run
  // down in the moment between the watch starting and SIGTERM; whether it did is read from the
  // database afterwards, so the check below is never skipped, nor passed by chance.
  constexpr int kJobs = 30;
  v1::CalibrationJob job;
  for (int k = 0; k < kJobs; ++k) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + seconds(60));
    ASSERT_TRUE(calibration->StartCalibration(&context, start, &job).ok());
  }

  grpc::ClientContext position_context, job_context;
  position_context.set_deadline(std::chrono::system_clock::now() + seconds(120));
  job_context.set_deadline(std::chrono::system_clock::now() + seconds(120));
  std::thread position_watcher([&] {
    v1::WatchPositionsRequest request;
    auto reader = positions->WatchPositions(&position_context, request);
    v1::TagPosition p;
    while (reader->Read(&p)) {
    }
    reader->Finish();
  });
  grpc::Status job_end;
  std::atomic<bool> job_watch_open{false};
  std::thread job_watcher([&] {
    v1::WatchJobRequest request;
    request.set_job_id(job.job_id());
    auto reader = calibration->WatchJob(&job_context, request);
    v1::CalibrationJob update;
    while (reader->Read(&update)) job_watch_open = true;  // the server sends the job first
    job_end = reader->Finish();
  });
  // Both watches open on the server: the job watch has had the job's state, the position watch
  // is logged as started.
  const auto until = std::chrono::steady_clock::now() + seconds(60);
  while (!job_watch_open && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(milliseconds(5));
  }
  EXPECT_TRUE(job_watch_open) << server_.Log();
  EXPECT_TRUE(server_.WaitForLog("event=positions.watch_started", seconds(60))) << server_.Log();

  const auto [code, took] = StopTimed(server_);
  std::printf("SIGTERM with a position watcher and a job watcher: exit %d after %lld ms\n", code,
              static_cast<long long>(took.count()));
  EXPECT_EQ(code, 0) << server_.Log();
  EXPECT_LT(took, kDockerGrace) << server_.Log();
  position_watcher.join();
  job_watcher.join();

  // What the jobs were at SIGTERM, from the database: the watched job was cancelled by the
  // shutdown (queued, or running, then: the server ends job watches before it stops its jobs),
  // so its watch must have been told to go away rather than seeing the job end.
  storage::StoreOptions options;
  options.path = db_;
  auto store = storage::Store::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  auto jobs = (*store)->calibrations().ListJobs();
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  int succeeded = 0;
  for (const calibration::CalibrationJob& j : *jobs) {
    succeeded += j.status == calibration::JobStatus::kSucceeded;
  }
  auto watched = (*store)->calibrations().GetJob(job.job_id());
  ASSERT_TRUE(watched.ok()) << watched.status();
  std::printf("%d of %d jobs done by SIGTERM; the watched job %s, its watch ended with %d: %s\n",
              succeeded, kJobs, calibration::JobStatusName(watched->status).c_str(),
              job_end.error_code(), job_end.error_message().c_str());
  ASSERT_EQ(watched->status, calibration::JobStatus::kCancelled)
      << "the watched job ended before SIGTERM: the jobs ahead of it are too little work";
  EXPECT_EQ(job_end.error_code(), grpc::StatusCode::UNAVAILABLE) << job_end.error_message();
}

}  // namespace
}  // namespace uwb
