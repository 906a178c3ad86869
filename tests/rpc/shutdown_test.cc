// SIGTERM as `docker stop` sends it: the real uwb-server binary with clients still attached (an
// idle channel, an open ingest stream, a position watcher, a job watcher) must exit 0 well
// inside Docker's 10 s grace, and every acknowledged sample must be in the database afterwards.
#include <signal.h>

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

std::shared_ptr<grpc::Channel> ConnectedChannel(int port) {
  client::Connection c;
  c.server = absl::StrCat("127.0.0.1:", port);
  std::shared_ptr<grpc::Channel> channel = *client::MakeChannel(c);
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_wait_for_ready(true);
  context.set_deadline(std::chrono::system_clock::now() + seconds(20));
  grpc::health::v1::HealthCheckResponse response;
  EXPECT_TRUE(stub->Check(&context, {}, &response).ok());
  return channel;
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
        server_({"--listen", absl::StrCat("127.0.0.1:", port_), "--db", db_, "--insecure-no-auth"},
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
  v1::CalibrationJob job;
  // One worker: the last of these jobs is still queued or running at SIGTERM.
  for (int k = 0; k < 12; ++k) {
    grpc::ClientContext context;
    ASSERT_TRUE(calibration->StartCalibration(&context, start, &job).ok());
  }

  grpc::ClientContext position_context, job_context;
  std::thread position_watcher([&] {
    v1::WatchPositionsRequest request;
    auto reader = positions->WatchPositions(&position_context, request);
    v1::TagPosition p;
    while (reader->Read(&p)) {
    }
    reader->Finish();
  });
  grpc::Status job_end;
  std::thread job_watcher([&] {
    v1::WatchJobRequest request;
    request.set_job_id(job.job_id());
    auto reader = calibration->WatchJob(&job_context, request);
    v1::CalibrationJob update;
    while (reader->Read(&update)) {
    }
    job_end = reader->Finish();
  });
  std::this_thread::sleep_for(milliseconds(500));  // both watches open on the server
  v1::CalibrationJob before;
  {
    grpc::ClientContext context;
    v1::GetJobRequest request;
    request.set_job_id(job.job_id());
    ASSERT_TRUE(calibration->GetJob(&context, request, &before).ok());
  }

  const auto [code, took] = StopTimed(server_);
  std::printf("SIGTERM with a position watcher and a job watcher: exit %d after %lld ms\n", code,
              static_cast<long long>(took.count()));
  EXPECT_EQ(code, 0) << server_.Log();
  EXPECT_LT(took, kDockerGrace) << server_.Log();
  position_watcher.join();
  job_watcher.join();
  std::printf("the job (status %s at SIGTERM) watch ended with %d: %s\n",
              v1::JobStatus_Name(before.status()).c_str(), job_end.error_code(),
              job_end.error_message().c_str());
  if (before.status() == v1::JOB_STATUS_RUNNING || before.status() == v1::JOB_STATUS_QUEUED) {
    EXPECT_EQ(job_end.error_code(), grpc::StatusCode::UNAVAILABLE) << job_end.error_message();
  }
}

}  // namespace
}  // namespace uwb
