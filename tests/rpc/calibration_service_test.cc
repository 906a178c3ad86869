// Fleet calibration through the real server: samples ingested over gRPC into SQLite, jobs run
// on the server's workers, results read back over gRPC and checked against the simulator.
#include <cmath>

#include "absl/strings/str_cat.h"
#include "client/calibration_request.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "gtest/gtest.h"
#include "server/core/antenna_delay.h"
#include "tests/rpc/test_server.h"
#include "tests/util/gate.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb {
namespace {

class CalibrationServiceTest : public ::testing::Test {
 protected:
  void SetUp() override { StartWith(test::WithTestTokens()); }

  // Starts the server (again, on the same database) with `config`: for a test that needs a hook.
  void StartWith(ServerConfig config) {
    server_.reset();
    server_ = test::StartServer(dir_, std::move(config));
    ASSERT_NE(server_, nullptr);
    op_ = test::ConnectionTo(*server_, test::kOperatorToken);
    stub_ = v1::Calibration::NewStub(*client::MakeChannel(op_));
  }

  void Ingest(const std::vector<RangingSample>& samples) {
    client::GatewayOptions options;
    options.gateway_id = "gw-cal";
    options.max_reconnects = 2;
    client::GatewayStream stream(test::ConnectionTo(*server_, test::kGatewayToken), options);
    for (const RangingSample& s : samples) ASSERT_TRUE(stream.Add(s).ok());
    ASSERT_TRUE(stream.Close().ok());
    ASSERT_EQ(stream.totals().accepted + stream.totals().duplicates,
              static_cast<int64_t>(samples.size()));
  }

  void RegisterAnchors(const sim::Truth& truth) {
    auto fleet = v1::Fleet::NewStub(*client::MakeChannel(op_));
    for (const sim::TruthDevice& d : truth.devices) {
      v1::CreateDeviceRequest request;
      request.mutable_device()->set_id(d.id);
      request.mutable_device()->set_role(d.is_anchor ? v1::DEVICE_ROLE_ANCHOR
                                                     : v1::DEVICE_ROLE_TAG);
      if (d.position_m) {
        request.mutable_device()->mutable_position()->set_x_m(d.position_m->x());
        request.mutable_device()->mutable_position()->set_y_m(d.position_m->y());
        request.mutable_device()->mutable_position()->set_z_m(d.position_m->z());
      }
      grpc::ClientContext context;
      client::AttachToken(op_, context);
      v1::Device created;
      ASSERT_TRUE(fleet->CreateDevice(&context, request, &created).ok());
    }
  }

  grpc::Status Start(const v1::StartCalibrationRequest& request, v1::CalibrationJob* job) {
    grpc::ClientContext context;
    client::AttachToken(op_, context);
    return stub_->StartCalibration(&context, request, job);
  }

  // Follows the job with WatchJob until it ends; returns its last state.
  v1::CalibrationJob Watch(int64_t job_id, v1::JobStatus* first_seen = nullptr) {
    grpc::ClientContext context;
    client::AttachToken(op_, context);
    v1::WatchJobRequest request;
    request.set_job_id(job_id);
    auto reader = stub_->WatchJob(&context, request);
    v1::CalibrationJob job;
    bool first = true;
    for (v1::CalibrationJob update; reader->Read(&update); first = false) {
      if (first && first_seen != nullptr) *first_seen = update.status();
      job = update;
    }
    EXPECT_TRUE(reader->Finish().ok());
    return job;
  }

  v1::CalibrationJob Run(const std::string& method, const std::string& reference) {
    absl::StatusOr<v1::StartCalibrationRequest> request =
        client::CalibrationRequestFromWords(method, reference);
    EXPECT_TRUE(request.ok()) << request.status();
    v1::CalibrationJob job;
    const grpc::Status s = Start(*request, &job);
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(job.status(), v1::JOB_STATUS_QUEUED);
    return Watch(job.job_id());
  }

  test::TempDir dir_{"calibration-service"};
  std::unique_ptr<UwbServer> server_;
  client::Connection op_;
  std::unique_ptr<v1::Calibration::Stub> stub_;
};

TEST_F(CalibrationServiceTest, PaperJigTableOneThroughTheServer) {
  const sim::Simulation sim = sim::SimulateJig({}, {}, {}, 1);
  Ingest(sim.samples);
  double official_worst = 0;
  for (const char* method : {"none", "rough", "official", "paper", "best"}) {
    SCOPED_TRACE(method);
    const v1::CalibrationJob job = Run(method, "jig:2");
    ASSERT_EQ(job.status(), v1::JOB_STATUS_SUCCEEDED) << job.error();
    EXPECT_EQ(job.progress_percent(), 100.0);
    ASSERT_EQ(job.report().pairs_size(), 6);
    ASSERT_EQ(job.report().devices_size(), 4);
    for (const v1::PairError& p : job.report().pairs()) {
      EXPECT_EQ(p.samples(), 900);
      EXPECT_NEAR(p.mean_error_before_m(), 154.2, 0.6);  // Table 1 "No"
      const double after = std::abs(p.mean_error_after_m());
      if (std::string(method) == "paper" || std::string(method) == "best") {
        EXPECT_LT(after, 0.003) << p.initiator() << "->" << p.responder();
      }
      if (std::string(method) == "official") official_worst = std::max(official_worst, after);
    }
    for (const v1::DeviceDelay& d : job.report().devices()) {
      const sim::TruthDevice* truth = sim.truth.Find(d.id());
      ASSERT_NE(truth, nullptr);
      EXPECT_EQ(d.tx_antenna_delay_ticks(), AntennaDelayRegister(d.delay_ticks()));
      EXPECT_EQ(d.rx_antenna_delay_ticks(), d.tx_antenna_delay_ticks());
      if (std::string(method) == "best") {
        EXPECT_NEAR(d.delay_ticks(), truth->delay_ticks, 1.5) << d.id();
        EXPECT_TRUE(d.has_stderr_ticks());
      }
      if (std::string(method) == "rough") {
        EXPECT_FALSE(d.has_stderr_ticks());
      }
    }
  }
  EXPECT_GT(official_worst, 0.03) << "official (SDS-TWR) should be measurably worse";
}

// A pair with too few samples is left out and listed with its count, and the request's
// min_samples_per_pair decides what "too few" is; the report's sample counts are the solver's.
TEST_F(CalibrationServiceTest, ThinPairsAreExcludedAndListedByTheRequestsMinimum) {
  const sim::Simulation sim = sim::SimulateJig({}, {}, {}, 3);
  std::vector<RangingSample> kept;
  std::string thin_a, thin_b;
  int thin = 0;
  for (const RangingSample& s : sim.samples) {
    if (thin_a.empty()) thin_a = s.initiator, thin_b = s.responder;
    const bool in_thin = s.initiator == thin_a && s.responder == thin_b;
    if (in_thin && ++thin > 12) continue;
    kept.push_back(s);
  }
  Ingest(kept);
  v1::StartCalibrationRequest request = *client::CalibrationRequestFromWords("best", "jig:2");
  v1::CalibrationJob job;
  ASSERT_TRUE(Start(request, &job).ok());
  job = Watch(job.job_id());
  ASSERT_EQ(job.status(), v1::JOB_STATUS_SUCCEEDED) << job.error();
  ASSERT_EQ(job.report().excluded_pairs_size(), 1);
  const v1::ExcludedPair& excluded = job.report().excluded_pairs(0);
  EXPECT_EQ(excluded.initiator(), thin_a);
  EXPECT_EQ(excluded.responder(), thin_b);
  EXPECT_EQ(excluded.samples(), 12);
  EXPECT_NE(excluded.reason().find("20"), std::string::npos) << excluded.reason();
  EXPECT_EQ(job.report().pairs_size(), 5);
  EXPECT_EQ(job.report().samples_used(), static_cast<int64_t>(kept.size()) - 12);
  EXPECT_GT(job.report().iterations(), 0);
  EXPECT_GT(job.report().speed_of_light_mps(), 2.99e8);
  for (const v1::PairError& p : job.report().pairs()) {
    EXPECT_TRUE(p.has_median_error_after_m() && p.has_robust_std_after_m());
  }

  request.set_min_samples_per_pair(10);  // now the thin pair is enough
  ASSERT_TRUE(Start(request, &job).ok());
  job = Watch(job.job_id());
  ASSERT_EQ(job.status(), v1::JOB_STATUS_SUCCEEDED) << job.error();
  EXPECT_EQ(job.report().excluded_pairs_size(), 0);
  EXPECT_EQ(job.report().pairs_size(), 6);
  EXPECT_EQ(job.report().samples_used(), static_cast<int64_t>(kept.size()));
}

TEST_F(CalibrationServiceTest, SurveyedSiteUsesRegisteredPositions) {
  sim::SiteParams site;
  site.anchors = 8;
  site.tags = 0;
  const sim::Simulation sim = sim::SimulateSite(site, {}, {}, 2);
  RegisterAnchors(sim.truth);
  Ingest(sim.samples);
  const v1::CalibrationJob job = Run("best", "surveyed");
  ASSERT_EQ(job.status(), v1::JOB_STATUS_SUCCEEDED) << job.error();
  double sum = 0;
  for (const v1::DeviceDelay& d : job.report().devices()) {
    const double e = d.delay_ticks() - sim.truth.Find(d.id())->delay_ticks;
    sum += e * e;
  }
  EXPECT_LT(std::sqrt(sum / job.report().devices_size()), 1.0);
}

TEST_F(CalibrationServiceTest, BipartiteGraphFailsNamingTheFix) {
  sim::SiteParams site;
  site.anchors = 4;
  site.tags = 2;
  site.anchor_samples_min = site.anchor_samples_max = 0;  // tags range anchors, nothing else
  site.duration_s = 5;
  const sim::Simulation sim = sim::SimulateSite(site, {}, {}, 3);
  RegisterAnchors(sim.truth);
  Ingest(sim.samples);
  // Explicit pairs: the tags' distances are unknown to `surveyed`, give one per anchor-tag.
  v1::StartCalibrationRequest request;
  request.set_method(v1::CALIBRATION_METHOD_BEST);
  for (const char* tag : {"T0", "T1"}) {
    for (int a = 0; a < 4; ++a) {
      v1::PairDistance* p = request.mutable_reference()->add_pairs();
      p->set_a(absl::StrCat("A", a));
      p->set_b(tag);
      p->set_distance_m(5.0);
    }
  }
  v1::CalibrationJob job;
  ASSERT_TRUE(Start(request, &job).ok());
  job = Watch(job.job_id());
  EXPECT_EQ(job.status(), v1::JOB_STATUS_FAILED);
  EXPECT_EQ(job.error_code(), static_cast<int>(grpc::StatusCode::FAILED_PRECONDITION));
  EXPECT_NE(job.error().find("bipartite"), std::string::npos) << job.error();
  EXPECT_NE(job.error().find("odd cycle"), std::string::npos) << job.error();
}

TEST_F(CalibrationServiceTest, DisconnectedGraphFailsNamingTheDevices) {
  sim::JigParams jig{.devices = 3, .distance_m = 2, .samples_per_pair = 50};
  std::vector<RangingSample> samples = sim::SimulateJig(jig, {}, {}, 4).samples;
  std::vector<RangingSample> other = sim::SimulateJig(jig, {}, {}, 5).samples;
  for (RangingSample& s : other) {
    s.initiator = absl::StrCat("B-", s.initiator);
    s.responder = absl::StrCat("B-", s.responder);
    *s.seq += 1000000;
  }
  samples.insert(samples.end(), other.begin(), other.end());
  Ingest(samples);
  const v1::CalibrationJob job = Run("paper", "jig:2");
  EXPECT_EQ(job.status(), v1::JOB_STATUS_FAILED);
  EXPECT_EQ(job.error_code(), static_cast<int>(grpc::StatusCode::FAILED_PRECONDITION));
  EXPECT_NE(job.error().find("not connected"), std::string::npos) << job.error();
  EXPECT_NE(job.error().find("B-A0"), std::string::npos) << job.error();
}

TEST_F(CalibrationServiceTest, BadRequestsAreRefusedAtOnce) {
  // The method unset (or a client sending a value this server does not know), each named.
  v1::StartCalibrationRequest request;
  request.mutable_reference()->set_jig_distance_m(2);
  v1::CalibrationJob job;
  grpc::Status s = Start(request, &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("CALIBRATION_METHOD_UNSPECIFIED"), std::string::npos)
      << s.error_message();
  request.set_method(static_cast<v1::CalibrationMethod>(77));
  s = Start(request, &job);
  EXPECT_NE(s.error_message().find("method = 77"), std::string::npos) << s.error_message();
  request.set_method(v1::CALIBRATION_METHOD_BEST);
  request.clear_reference();
  s = Start(request, &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("reference: give"), std::string::npos) << s.error_message();
  request.mutable_reference()->set_surveyed(true);  // nobody has a position
  s = Start(request, &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(s.error_message().find("--position"), std::string::npos) << s.error_message();
  request.clear_reference();
  for (double bad : {-3.0, 0.0, 1000.5, std::nan("")}) {
    request.mutable_reference()->set_jig_distance_m(bad);
    s = Start(request, &job);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << bad;
    EXPECT_NE(s.error_message().find("reference.jig_distance_m"), std::string::npos)
        << s.error_message();
  }
  request.clear_reference();
  v1::PairDistance* same = request.mutable_reference()->add_pairs();
  same->set_a("A0");
  same->set_b("A0");
  same->set_distance_m(2);
  s = Start(request, &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("reference.pairs[0]"), std::string::npos) << s.error_message();
}

TEST_F(CalibrationServiceTest, CancelQueuedAndRunningJobs) {
  // The single worker is held once the first job is stored as running, before it reads a
  // sample: the first job stays running, and the second queued behind it, for as long as the
  // test needs, however fast the machine. Opened when the test ends, however it ends, so the
  // server's shutdown never waits for a held worker.
  const auto gate = std::make_shared<test::Gate>();
  ServerConfig config = test::WithTestTokens();
  config.jobs.workers = 1;
  config.jobs.on_running = [gate](int64_t) { gate->Pass(); };
  test::OpenOnExit open_gate(*gate);
  StartWith(config);
  if (HasFatalFailure()) return;
  Ingest(sim::SimulateJig({}, {}, {}, 6).samples);
  v1::StartCalibrationRequest request = *client::CalibrationRequestFromWords("paper", "jig:2");
  v1::CalibrationJob running, queued;
  ASSERT_TRUE(Start(request, &running).ok());
  ASSERT_TRUE(Start(request, &queued).ok());
  auto cancel = [&](int64_t id) {
    grpc::ClientContext context;
    client::AttachToken(op_, context);
    v1::CancelJobRequest r;
    r.set_job_id(id);
    v1::CalibrationJob out;
    return std::make_pair(stub_->CancelJob(&context, r, &out), out);
  };
  auto get = [&](int64_t id) {
    grpc::ClientContext context;
    client::AttachToken(op_, context);
    v1::GetJobRequest r;
    r.set_job_id(id);
    v1::CalibrationJob out;
    EXPECT_TRUE(stub_->GetJob(&context, r, &out).ok());
    return out;
  };
  ASSERT_TRUE(gate->WaitArrived(1)) << "the worker never ran the first job";
  EXPECT_EQ(get(queued.job_id()).status(), v1::JOB_STATUS_QUEUED);
  auto [queued_status, queued_job] = cancel(queued.job_id());
  ASSERT_TRUE(queued_status.ok()) << queued_status.error_message();
  EXPECT_EQ(queued_job.status(), v1::JOB_STATUS_CANCELLED);
  // The first job runs (held before its first read); cancelled, it stops at its next check.
  ASSERT_EQ(get(running.job_id()).status(), v1::JOB_STATUS_RUNNING);
  const auto [running_status, running_job] = cancel(running.job_id());
  ASSERT_TRUE(running_status.ok()) << running_status.error_message();
  EXPECT_EQ(running_job.status(), v1::JOB_STATUS_RUNNING) << "the cancel is taken while it runs";
  gate->Open();
  EXPECT_EQ(Watch(running.job_id()).status(), v1::JOB_STATUS_CANCELLED);
  EXPECT_EQ(Watch(queued.job_id()).status(), v1::JOB_STATUS_CANCELLED) << "it never ran";
  // Finished jobs cannot be cancelled.
  EXPECT_EQ(cancel(running.job_id()).first.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
}

TEST_F(CalibrationServiceTest, ActivateAndDeviceConfig) {
  Ingest(sim::SimulateJig({}, {}, {}, 7).samples);
  const v1::CalibrationJob job = Run("best", "jig:2");
  ASSERT_EQ(job.status(), v1::JOB_STATUS_SUCCEEDED);
  auto config = [&](const std::string& token, v1::GetDeviceConfigResponse* out,
                    std::vector<std::string> devices = {}) {
    grpc::ClientContext context;
    client::AttachToken(test::ConnectionTo(*server_, token), context);
    v1::GetDeviceConfigRequest request;
    for (const std::string& d : devices) request.add_devices(d);
    return stub_->GetDeviceConfig(&context, request, out);
  };
  v1::GetDeviceConfigResponse response;
  EXPECT_EQ(config(test::kGatewayToken, &response).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);  // nothing active yet
  {
    grpc::ClientContext context;
    client::AttachToken(op_, context);
    v1::ActivateCalibrationRequest r;
    r.set_job_id(job.job_id());
    v1::ActivateCalibrationResponse activated;
    ASSERT_TRUE(stub_->ActivateCalibration(&context, r, &activated).ok());
    EXPECT_GT(activated.activated_ns(), 0);
  }
  ASSERT_TRUE(config(test::kGatewayToken, &response).ok());  // gateways program registers
  EXPECT_EQ(response.job_id(), job.job_id());
  ASSERT_EQ(response.devices_size(), 4);
  for (const v1::DeviceConfig& d : response.devices()) {
    EXPECT_EQ(d.tx_antenna_delay_ticks(), AntennaDelayRegister(d.delay_ticks()));
    EXPECT_EQ(d.rx_antenna_delay_ticks(), d.tx_antenna_delay_ticks());
    EXPECT_NEAR(d.tx_antenna_delay_ticks(), 16436, 200);
  }
  // A gateway asks for its own devices only.
  v1::GetDeviceConfigResponse some;
  ASSERT_TRUE(config(test::kGatewayToken, &some, {"T0", "A1"}).ok());
  ASSERT_EQ(some.devices_size(), 2);
  std::set<std::string> ids;
  for (const v1::DeviceConfig& d : some.devices()) ids.insert(d.id());
  EXPECT_EQ(ids, (std::set<std::string>{"A1", "T0"}));
  const grpc::Status unknown = config(test::kGatewayToken, &some, {"A1", "NOPE"});
  EXPECT_EQ(unknown.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(unknown.error_message().find("'NOPE'"), std::string::npos) << unknown.error_message();
  EXPECT_TRUE(Watch(job.job_id()).active());
}

TEST(CalibrationJobsTest, JobsLeftRunningByAStoppedServerAreMarkedFailed) {
  test::TempDir dir("calibration-restart");
  {
    storage::StoreOptions options;
    options.path = (dir.path() / "uwb.db").string();
    auto store = storage::Store::Open(options);
    ASSERT_TRUE(store.ok());
    auto job = (*store)->calibrations().CreateJob(calibration::Method::kBest, "{}");
    ASSERT_TRUE((*store)->calibrations().SetStatus(job->id, calibration::JobStatus::kRunning).ok());
  }
  auto server = test::StartServer(dir);
  auto job = server->store().calibrations().GetJob(1);
  ASSERT_TRUE(job.ok());
  EXPECT_EQ(job->status, calibration::JobStatus::kFailed);
  EXPECT_NE(job->error.find("server stopped"), std::string::npos) << job->error;
}

// Issue 10 item 10: `calibrate --reference jig:2` on site data "succeeded" with delays ~1500
// ticks off and activation took it. Now the job says bad, with reasons, and activation refuses
// it with FAILED_PRECONDITION unless forced; the surveyed calibration of the same data is good.
TEST_F(CalibrationServiceTest, JigReferenceOnSiteDataIsBadAndActivationNeedsForce) {
  sim::SiteParams site;
  site.anchors = 8;
  site.tags = 0;
  const sim::Simulation sim = sim::SimulateSite(site, {}, {}, 3);
  RegisterAnchors(sim.truth);
  Ingest(sim.samples);
  auto activate = [&](int64_t job_id, bool force) {
    grpc::ClientContext context;
    client::AttachToken(op_, context);
    v1::ActivateCalibrationRequest r;
    r.set_job_id(job_id);
    r.set_force(force);
    v1::ActivateCalibrationResponse activated;
    return stub_->ActivateCalibration(&context, r, &activated);
  };

  const v1::CalibrationJob good = Run("best", "surveyed");
  ASSERT_EQ(good.status(), v1::JOB_STATUS_SUCCEEDED) << good.error();
  EXPECT_EQ(good.verdict(), v1::CALIBRATION_VERDICT_GOOD)
      << (good.verdict_reasons_size() ? good.verdict_reasons(0) : "");
  EXPECT_TRUE(activate(good.job_id(), false).ok());

  const v1::CalibrationJob wrong = Run("paper", "jig:2");
  ASSERT_EQ(wrong.status(), v1::JOB_STATUS_SUCCEEDED) << wrong.error();
  ASSERT_EQ(wrong.verdict(), v1::CALIBRATION_VERDICT_BAD);
  ASSERT_GT(wrong.verdict_reasons_size(), 0);
  const grpc::Status refused = activate(wrong.job_id(), false);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(refused.error_message().find("verdict bad"), std::string::npos)
      << refused.error_message();
  EXPECT_NE(refused.error_message().find(wrong.verdict_reasons(0)), std::string::npos)
      << "expected the reasons in: " << refused.error_message();
  EXPECT_NE(refused.error_message().find("--force"), std::string::npos);

  // Still the good one; the verdict is stored with the job and listed.
  v1::ListJobsResponse list;
  {
    grpc::ClientContext context;
    client::AttachToken(op_, context);
    ASSERT_TRUE(stub_->ListJobs(&context, v1::ListJobsRequest(), &list).ok());
  }
  ASSERT_EQ(list.jobs_size(), 2);
  EXPECT_EQ(list.jobs(0).verdict(), v1::CALIBRATION_VERDICT_BAD);
  EXPECT_FALSE(list.jobs(0).active());
  EXPECT_TRUE(list.jobs(1).active());

  EXPECT_TRUE(activate(wrong.job_id(), true).ok());
  grpc::ClientContext context;
  client::AttachToken(op_, context);
  v1::GetJobRequest get;
  get.set_job_id(wrong.job_id());
  v1::CalibrationJob now;
  ASSERT_TRUE(stub_->GetJob(&context, get, &now).ok());
  EXPECT_TRUE(now.active());
  EXPECT_EQ(now.verdict_reasons_size(), wrong.verdict_reasons_size());
}

}  // namespace
}  // namespace uwb
