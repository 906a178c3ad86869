// GET /metrics after a simulated walk ingested over gRPC (with resends and a refused sample)
// and a calibration job, parsed by the Prometheus project's own Python parser; and readiness
// (/readyz, uwb_ready) following the database's ability to take writes.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>

#include "absl/strings/str_cat.h"
#include "client/gateway_stream.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "tests/http/http_fixture.h"

namespace uwb {
namespace {

using test::kOperatorToken;
using test::kViewerToken;

// The families of the exposition text as the Prometheus parser read them.
google::protobuf::Struct ParseWithPrometheus(const test::TempDir& dir, const std::string& text) {
  const std::string in = (dir.path() / "metrics.txt").string();
  const std::string out = (dir.path() / "metrics.json").string();
  std::ofstream(in) << text;
  const std::string command =
      absl::StrCat(UWB_PYTHON, " ", UWB_PARSE_METRICS, " < ", in, " > ", out);
  EXPECT_EQ(std::system(command.c_str()), 0)
      << "the parser (" << UWB_PYTHON << " with python3-prometheus-client) refused:\n"
      << text;
  std::ifstream json_file(out);
  const std::string json((std::istreambuf_iterator<char>(json_file)), {});
  google::protobuf::Struct families;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, &families).ok()) << json;
  return families;
}

// The value of the sample `name` whose labels include `labels`; NaN when absent.
double Value(const google::protobuf::Struct& families, const std::string& family,
             const std::string& name, const std::map<std::string, std::string>& labels = {}) {
  auto f = families.fields().find(family);
  if (f == families.fields().end()) return std::nan("");
  for (const auto& sample : f->second.struct_value().fields().at("samples").list_value().values()) {
    const auto& s = sample.struct_value().fields();
    if (s.at("name").string_value() != name) continue;
    bool match = true;
    for (const auto& [k, v] : labels) {
      auto l = s.at("labels").struct_value().fields().find(k);
      match = match && l != s.at("labels").struct_value().fields().end() &&
              l->second.string_value() == v;
    }
    if (match) return s.at("value").number_value();
  }
  return std::nan("");
}

std::string TypeOf(const google::protobuf::Struct& families, const std::string& family) {
  auto f = families.fields().find(family);
  return f == families.fields().end() ? "absent"
                                      : f->second.struct_value().fields().at("type").string_value();
}

TEST(MetricsTest, TheExpositionParsesAndCountsWhatHappened) {
  test::TempDir dir("http-metrics");
  ServerConfig config = test::WithHttp();
  test::TrackerClock clock;
  clock.Install(config);
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const sim::Simulation walk = test::SimulatedWalk(2, 2, 11);
  test::RegisterDevices(*server, walk);
  // Subscribed before the first fix: a subscription starts at the end of the feed's history.
  test::FeedReader feed(*server, "/api/v1/feed", kViewerToken);
  ASSERT_TRUE(feed.WaitFor(
      [](const auto& events) { return !events.empty() && events[0].name == "subscribed"; },
      test::kWaitLimit));
  test::IngestOverGrpc(*server, "gw-walk", walk.samples);
  test::IngestOverGrpc(*server, "gw-walk", walk.samples);  // every sample a resend
  std::vector<RangingSample> bad = {walk.samples[0]};
  bad[0].responder = bad[0].initiator;  // ranging with itself: refused by the ingest policy
  test::IngestOverGrpc(*server, "gw-odd", bad);
  // A calibration job that runs to its end (succeeded or failed, both have a duration).
  httplib::Result started =
      test::HttpSend(*server, "POST", "/api/v1/calibration/jobs", kOperatorToken,
                     R"({"method":"CALIBRATION_METHOD_BEST","reference":{"surveyed":true}})");
  ASSERT_TRUE(started);
  ASSERT_EQ(started->status, 201) << started->body;
  std::string job;
  test::WaitUntil([&] {
    httplib::Result r = test::HttpGet(*server, "/api/v1/calibration/jobs/1", kViewerToken);
    job = r ? r->body : "no reply";
    return job.find("SUCCEEDED") != std::string::npos || job.find("FAILED") != std::string::npos;
  });
  const bool succeeded = job.find("JOB_STATUS_SUCCEEDED") != std::string::npos;
  ASSERT_TRUE(succeeded || job.find("JOB_STATUS_FAILED") != std::string::npos) << job;
  httplib::Result report =
      test::HttpGet(*server, "/api/v1/calibration/jobs/1/report", kViewerToken);
  ASSERT_TRUE(report);
  EXPECT_EQ(report->status, succeeded ? 200 : 400) << report->body;
  // The last epochs solved and stored, and every fix handed to the feed's one client.
  ASSERT_TRUE(test::SettleTracker(*server, clock));
  const int64_t solved = server->tracker().stats().fixes;
  ASSERT_TRUE(feed.WaitFor(
      [&](const auto& events) { return test::CountPositions(events) >= solved; }, test::kWaitLimit))
      << test::CountPositions(feed.events()) << " of " << solved;

  httplib::Result r = test::HttpGet(*server, "/metrics", kViewerToken);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200);
  EXPECT_EQ(r->get_header_value("Content-Type"), "text/plain; version=0.0.4; charset=utf-8");
  const google::protobuf::Struct m = ParseWithPrometheus(dir, r->body);

  const double n = static_cast<double>(walk.samples.size());
  EXPECT_EQ(TypeOf(m, "uwb_ingest_samples"), "counter");
  EXPECT_EQ(Value(m, "uwb_ingest_samples", "uwb_ingest_samples_total", {{"gateway", "gw-walk"}}),
            n);
  EXPECT_EQ(Value(m, "uwb_ingest_duplicate_samples", "uwb_ingest_duplicate_samples_total",
                  {{"gateway", "gw-walk"}}),
            n);
  EXPECT_EQ(Value(m, "uwb_ingest_rejected_samples", "uwb_ingest_rejected_samples_total",
                  {{"gateway", "gw-odd"}}),
            1);
  EXPECT_EQ(Value(m, "uwb_store_samples_inserted", "uwb_store_samples_inserted_total"), n);
  EXPECT_EQ(Value(m, "uwb_store_samples_duplicate", "uwb_store_samples_duplicate_total"), n);

  // The commit latency histogram: cumulative buckets ending in +Inf = count = batches.
  EXPECT_EQ(TypeOf(m, "uwb_store_commit_latency_seconds"), "histogram");
  const double batches =
      Value(m, "uwb_store_batches_committed", "uwb_store_batches_committed_total");
  EXPECT_GT(batches, 0);
  EXPECT_EQ(Value(m, "uwb_store_commit_latency_seconds", "uwb_store_commit_latency_seconds_count"),
            batches);
  EXPECT_EQ(Value(m, "uwb_store_commit_latency_seconds", "uwb_store_commit_latency_seconds_bucket",
                  {{"le", "+Inf"}}),
            batches);
  EXPECT_LE(Value(m, "uwb_store_commit_latency_seconds", "uwb_store_commit_latency_seconds_bucket",
                  {{"le", "0.001"}}),
            Value(m, "uwb_store_commit_latency_seconds", "uwb_store_commit_latency_seconds_bucket",
                  {{"le", "0.1"}}));
  EXPECT_GT(Value(m, "uwb_store_commit_latency_seconds", "uwb_store_commit_latency_seconds_sum"),
            0);
  EXPECT_EQ(Value(m, "uwb_store_queue_samples", "uwb_store_queue_samples"), 0);

  const double fixes = Value(m, "uwb_tracker_fixes", "uwb_tracker_fixes_total");
  EXPECT_GT(fixes, 30);
  EXPECT_EQ(Value(m, "uwb_tracker_samples_dropped", "uwb_tracker_samples_dropped_total"), 0);
  EXPECT_EQ(Value(m, "uwb_tracker_tags", "uwb_tracker_tags"), 2);
  EXPECT_EQ(Value(m, "uwb_http_feed_clients", "uwb_http_feed_clients"), 1);
  EXPECT_EQ(Value(m, "uwb_http_feed_items_sent", "uwb_http_feed_items_sent_total"), fixes);
  EXPECT_EQ(Value(m, "uwb_streams_open", "uwb_streams_open", {{"role", "gateway"}}), 0);
  EXPECT_GT(Value(m, "uwb_database_bytes", "uwb_database_bytes", {{"file", "db"}}), 0);
  EXPECT_EQ(Value(m, "uwb_ready", "uwb_ready"), 1);
  const std::string status = succeeded ? "succeeded" : "failed";
  EXPECT_EQ(Value(m, "uwb_calibration_jobs", "uwb_calibration_jobs", {{"status", status}}), 1);
  EXPECT_EQ(Value(m, "uwb_calibration_job_duration_seconds",
                  "uwb_calibration_job_duration_seconds_count", {{"status", status}}),
            1);
}

TEST(MetricsTest, ReadinessFollowsTheDatabaseTakingWrites) {
  test::TempDir dir("http-ready");
  ServerConfig config = test::WithHttp();
  config.health_interval = std::chrono::milliseconds(50);
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  auto ready = [&] {
    httplib::Result r = test::HttpGet(*server, "/readyz", "");  // probes need no token
    return r ? r->status : -1;
  };
  auto wait_for = [&](int status) {  // the status seen last
    int seen = -1;
    test::WaitUntil([&] { return (seen = ready()) == status; });
    return seen;
  };
  EXPECT_EQ(wait_for(200), 200);
  // The file may not grow: the next batches fail to commit and readiness goes.
  ASSERT_TRUE(server->store().SetMaxSizeBytes(1).ok());
  {
    client::GatewayOptions options;
    options.gateway_id = "gw-full";
    options.max_reconnects = 0;
    client::GatewayStream stream(test::ConnectionTo(*server, test::kGatewayToken), options);
    for (const RangingSample& s : test::SimulatedWalk(10, 5, 3).samples) {
      if (!stream.Add(s).ok()) break;
    }
    EXPECT_FALSE(stream.Close().ok());
  }
  EXPECT_EQ(wait_for(503), 503);
  httplib::Result not_ready = test::HttpGet(*server, "/readyz", "");
  ASSERT_TRUE(not_ready);
  EXPECT_EQ(not_ready->body, R"({"status":"NOT_SERVING"})");
  httplib::Result live = test::HttpGet(*server, "/healthz", "");
  ASSERT_TRUE(live);
  EXPECT_EQ(live->status, 200);  // alive all the same: restarting would not help
  httplib::Result metrics = test::HttpGet(*server, "/metrics", kViewerToken);
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("\nuwb_ready 0\n"), std::string::npos);
  // Room again: ready again.
  ASSERT_TRUE(server->store().SetMaxSizeBytes(0).ok());
  EXPECT_EQ(wait_for(200), 200);
}

}  // namespace
}  // namespace uwb
