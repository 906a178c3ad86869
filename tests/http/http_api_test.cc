// The HTTP API against the real server: roles and errors exactly as gRPC gives them, JSON that
// parses back into the gRPC messages, positions of a simulated walk (ingested over gRPC) read
// with track time filters, and the listener's start-up checks.
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "client/connection.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "proto/json.h"
#include "tests/http/http_fixture.h"
#include "uwb/v1/fleet.grpc.pb.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb {
namespace {

using test::HttpGet;
using test::HttpSend;
using test::kGatewayToken;
using test::kOperatorToken;
using test::kViewerToken;
using test::Parse;

// The error body: exactly {"code", "message"}.
struct Error {
  std::string code, message;
};
Error ParseError(const std::string& json) {
  google::protobuf::Struct s;
  const auto status = google::protobuf::util::JsonStringToMessage(json, &s);
  EXPECT_TRUE(status.ok()) << json;
  EXPECT_EQ(s.fields_size(), 2) << json;
  return {s.fields().at("code").string_value(), s.fields().at("message").string_value()};
}

template <class Call>
grpc::Status GrpcAs(const UwbServer& server, const std::string& token, Call call) {
  const client::Connection c = test::ConnectionTo(server, token);
  grpc::ClientContext context;
  client::AttachToken(c, context);
  return call(*client::MakeChannel(c), context);
}

TEST(HttpApiTest, RolesAndErrorsAreTheGrpcOnes) {
  test::TempDir dir("http-roles");
  auto server = test::StartServer(dir, test::WithHttp());
  ASSERT_NE(server, nullptr);
  ASSERT_GT(server->http_port(), 0);
  const std::string device = R"({"id":"A1","role":"DEVICE_ROLE_ANCHOR","position":{"x_m":1}})";

  // No token, a malformed header, an unknown token: 401 with gRPC's UNAUTHENTICATED messages.
  httplib::Result none = HttpGet(*server, "/api/v1/devices", "");
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 401);
  EXPECT_EQ(none->get_header_value("WWW-Authenticate"), "Bearer");
  EXPECT_EQ(none->get_header_value("Content-Type"), "application/json");
  const grpc::Status grpc_none = GrpcAs(*server, "", [](auto channel, auto& context) {
    v1::ListDevicesResponse r;
    return v1::Fleet::NewStub(channel)->ListDevices(&context, {}, &r);
  });
  Error e = ParseError(none->body);
  EXPECT_EQ(e.code, "UNAUTHENTICATED");
  EXPECT_EQ(e.message, grpc_none.error_message());
  httplib::Result unknown = HttpGet(*server, "/api/v1/devices", "not-a-token-of-this-server");
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 401);
  EXPECT_EQ(ParseError(unknown->body).message, "the token is not recognised");
  httplib::Client raw("127.0.0.1", server->http_port());
  httplib::Result basic = raw.Get("/api/v1/devices", {{"Authorization", "Basic dXNlcjpwdw=="}});
  ASSERT_TRUE(basic);
  EXPECT_EQ(basic->status, 401);
  EXPECT_EQ(ParseError(basic->body).message, "the authorization metadata must be 'Bearer <token>'");

  // A viewer reads but may not write; a gateway may not read the fleet: 403 as gRPC says.
  httplib::Result viewer_post = HttpSend(*server, "POST", "/api/v1/devices", kViewerToken, device);
  ASSERT_TRUE(viewer_post);
  EXPECT_EQ(viewer_post->status, 403);
  const grpc::Status grpc_viewer_post = GrpcAs(*server, kViewerToken, [&](auto ch, auto& ctx) {
    v1::CreateDeviceRequest request;
    *request.mutable_device() = Parse<v1::Device>(device);
    v1::Device r;
    return v1::Fleet::NewStub(ch)->CreateDevice(&ctx, request, &r);
  });
  e = ParseError(viewer_post->body);
  EXPECT_EQ(e.code, "PERMISSION_DENIED");
  EXPECT_EQ(e.message, grpc_viewer_post.error_message());
  httplib::Result gateway_get = HttpGet(*server, "/api/v1/devices", kGatewayToken);
  ASSERT_TRUE(gateway_get);
  EXPECT_EQ(gateway_get->status, 403);
  EXPECT_EQ(ParseError(gateway_get->body).message,
            "role 'gateway' may not call this; it needs operator or viewer");
  for (const char* path : {"/metrics", "/api/v1/feed"}) {
    httplib::Result r = HttpGet(*server, path, kGatewayToken);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 403) << path;
    r = HttpGet(*server, path, "");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 401) << path;
  }
  // A viewer may not run calibrations either.
  httplib::Result viewer_start = HttpSend(*server, "POST", "/api/v1/calibration/jobs", kViewerToken,
                                          R"({"method":"CALIBRATION_METHOD_BEST"})");
  ASSERT_TRUE(viewer_start);
  EXPECT_EQ(viewer_start->status, 403);

  // The operator creates; the reply is the gRPC Device, created_ns set by the server.
  httplib::Result created = HttpSend(*server, "POST", "/api/v1/devices", kOperatorToken, device);
  ASSERT_TRUE(created);
  ASSERT_EQ(created->status, 201) << created->body;
  const v1::Device d = Parse<v1::Device>(created->body);
  EXPECT_EQ(d.id(), "A1");
  EXPECT_EQ(d.role(), v1::DEVICE_ROLE_ANCHOR);
  EXPECT_GT(d.created_ns(), 0);
  // Proto field names, int64 as strings (protobuf's JSON mapping), zero values printed.
  EXPECT_NE(created->body.find("\"created_ns\":\""), std::string::npos) << created->body;
  EXPECT_NE(created->body.find("\"z_m\":0"), std::string::npos) << created->body;
  httplib::Result again = HttpSend(*server, "POST", "/api/v1/devices", kOperatorToken, device);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 409);
  EXPECT_EQ(ParseError(again->body).code, "ALREADY_EXISTS");

  // The viewer reads it back, equal to what gRPC returns.
  httplib::Result got = HttpGet(*server, "/api/v1/devices/A1", kViewerToken);
  ASSERT_TRUE(got);
  ASSERT_EQ(got->status, 200);
  v1::Device grpc_device;
  ASSERT_TRUE(GrpcAs(*server, kViewerToken, [&](auto ch, auto& ctx) {
                v1::GetDeviceRequest request;
                request.set_id("A1");
                return v1::Fleet::NewStub(ch)->GetDevice(&ctx, request, &grpc_device);
              }).ok());
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(Parse<v1::Device>(got->body),
                                                                 grpc_device));
  httplib::Result list = HttpGet(*server, "/api/v1/devices?role=anchor", kViewerToken);
  ASSERT_TRUE(list);
  EXPECT_EQ(Parse<v1::ListDevicesResponse>(list->body).devices_size(), 1);
  list = HttpGet(*server, "/api/v1/devices?role=tag", kViewerToken);
  ASSERT_TRUE(list);
  EXPECT_EQ(Parse<v1::ListDevicesResponse>(list->body).devices_size(), 0);

  // NOT_FOUND with the gRPC message; 404.
  httplib::Result missing = HttpGet(*server, "/api/v1/devices/A9", kViewerToken);
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  const grpc::Status grpc_missing = GrpcAs(*server, kViewerToken, [](auto ch, auto& ctx) {
    v1::GetDeviceRequest request;
    request.set_id("A9");
    v1::Device r;
    return v1::Fleet::NewStub(ch)->GetDevice(&ctx, request, &r);
  });
  e = ParseError(missing->body);
  EXPECT_EQ(e.code, "NOT_FOUND");
  EXPECT_EQ(e.message, grpc_missing.error_message());

  // Bad input is INVALID_ARGUMENT naming what is wrong.
  struct Bad {
    std::string method, path, body, says;
  };
  for (const Bad& bad : std::vector<Bad>{
           {"GET", "/api/v1/devices?role=gateway", "", "role='gateway'"},
           {"GET", "/api/v1/devices?rol=tag", "", "query parameter 'rol' is not accepted"},
           {"POST", "/api/v1/devices", R"({"id":"A2","colour":"red"})", "colour"},
           {"POST", "/api/v1/devices", "{not json", "uwb.v1.Device"},
           {"POST", "/api/v1/devices", "", "needs a JSON uwb.v1.Device"},
           {"POST", "/api/v1/devices", R"({"id":"bad id!","role":"DEVICE_ROLE_TAG"})", "id"},
           {"PUT", "/api/v1/devices/A1", R"({"id":"A2","role":"DEVICE_ROLE_ANCHOR"})",
            "differs from the path's 'A1'"},
           {"GET", "/api/v1/positions/T1/track?from=yesterday", "", "from='yesterday'"},
           {"GET", "/api/v1/positions/T1/track?limit=-1", "", "limit='-1'"},
           {"GET", "/api/v1/calibration/jobs?limit=x", "", "limit='x'"},
           {"POST", "/api/v1/calibration/jobs/1/activate?force=yes", "", "force='yes'"},
           {"GET", "/api/v1/feed?topic=fences", "", "topic='fences'"},
       }) {
    SCOPED_TRACE(bad.method + " " + bad.path);
    httplib::Result r = bad.method == "GET"
                            ? HttpGet(*server, bad.path, kOperatorToken)
                            : HttpSend(*server, bad.method, bad.path, kOperatorToken, bad.body);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400);
    e = ParseError(r->body);
    EXPECT_EQ(e.code, "INVALID_ARGUMENT");
    EXPECT_NE(e.message.find(bad.says), std::string::npos) << e.message;
  }

  // Update and delete through their routes.
  httplib::Result updated = HttpSend(*server, "PUT", "/api/v1/devices/A1", kOperatorToken,
                                     R"({"role":"DEVICE_ROLE_ANCHOR","position":{"x_m":2}})");
  ASSERT_TRUE(updated);
  ASSERT_EQ(updated->status, 200) << updated->body;
  EXPECT_EQ(Parse<v1::Device>(updated->body).position().x_m(), 2);
  httplib::Result deleted = HttpSend(*server, "DELETE", "/api/v1/devices/A1", kOperatorToken, "");
  ASSERT_TRUE(deleted);
  EXPECT_EQ(deleted->status, 200);
  EXPECT_EQ(deleted->body, "{}");
  deleted = HttpSend(*server, "DELETE", "/api/v1/devices/A1", kOperatorToken, "");
  ASSERT_TRUE(deleted);
  EXPECT_EQ(deleted->status, 404);

  // Gateways: upsert by the operator, read by the viewer.
  httplib::Result gateway = HttpSend(*server, "PUT", "/api/v1/gateways/gw-1", kOperatorToken,
                                     R"({"description":"hall"})");
  ASSERT_TRUE(gateway);
  ASSERT_EQ(gateway->status, 200) << gateway->body;
  httplib::Result gateways = HttpGet(*server, "/api/v1/gateways", kViewerToken);
  ASSERT_TRUE(gateways);
  const v1::ListGatewaysResponse g = Parse<v1::ListGatewaysResponse>(gateways->body);
  ASSERT_EQ(g.gateways_size(), 1);
  EXPECT_EQ(g.gateways(0).description(), "hall");

  // Calibration reads: no jobs, a missing job, no active calibration.
  httplib::Result jobs = HttpGet(*server, "/api/v1/calibration/jobs", kViewerToken);
  ASSERT_TRUE(jobs);
  EXPECT_EQ(jobs->status, 200);
  EXPECT_EQ(jobs->body, R"({"jobs":[],"next_page_token":""})");
  httplib::Result job = HttpGet(*server, "/api/v1/calibration/jobs/7", kViewerToken);
  ASSERT_TRUE(job);
  EXPECT_EQ(job->status, 404);
  httplib::Result config = HttpGet(*server, "/api/v1/calibration/device-config", kGatewayToken);
  ASSERT_TRUE(config);
  EXPECT_EQ(config->status, 400);
  EXPECT_EQ(ParseError(config->body).code, "FAILED_PRECONDITION");

  // An unknown route is a JSON 404 too.
  httplib::Result nowhere = HttpGet(*server, "/api/v2/things", kViewerToken);
  ASSERT_TRUE(nowhere);
  EXPECT_EQ(nowhere->status, 404);
  EXPECT_EQ(ParseError(nowhere->body).code, "NOT_FOUND");
}

TEST(HttpApiTest, PositionsAndTracksWithTimeFiltersMatchGrpc) {
  test::TempDir dir("http-positions");
  ServerConfig config = test::WithHttp();
  test::TrackerClock clock;
  clock.Install(config);
  auto server = test::StartServer(dir, config);
  ASSERT_NE(server, nullptr);
  const sim::Simulation walk = test::SimulatedWalk(2, 3, 5);
  test::RegisterDevices(*server, walk);
  test::IngestOverGrpc(*server, "gw-walk", walk.samples);
  // Every fix solved (the last epochs too) and stored: nothing changes under the reads below.
  ASSERT_TRUE(test::SettleTracker(*server, clock));
  v1::GetTrackResponse grpc_track;
  ASSERT_TRUE(GrpcAs(*server, kViewerToken, [&](auto ch, auto& ctx) {
                v1::GetTrackRequest request;
                request.set_tag_id("T1");
                return v1::Positioning::NewStub(ch)->GetTrack(&ctx, request, &grpc_track);
              }).ok());
  ASSERT_GE(grpc_track.positions_size(), 25);  // ~31 epochs at 10 Hz in 3 s
  // JSON shows lengths to 0.1 mm (proto/json.h); every other field is gRPC's as it is.
  v1::GetTrackResponse shown = grpc_track;
  proto_json::RoundForDisplay(shown);
  ASSERT_FALSE(google::protobuf::util::MessageDifferencer::Equals(shown, grpc_track));

  httplib::Result latest = HttpGet(*server, "/api/v1/positions", kViewerToken);
  ASSERT_TRUE(latest);
  ASSERT_EQ(latest->status, 200);
  const v1::ListLatestResponse all = Parse<v1::ListLatestResponse>(latest->body);
  ASSERT_EQ(all.positions_size(), 2);
  EXPECT_EQ(all.positions(0).tag_id(), "T0");
  EXPECT_EQ(all.positions(1).tag_id(), "T1");
  httplib::Result one = HttpGet(*server, "/api/v1/positions/T1", kViewerToken);
  ASSERT_TRUE(one);
  ASSERT_EQ(one->status, 200);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(
      Parse<v1::TagPosition>(one->body), shown.positions(shown.positions_size() - 1)));
  httplib::Result none = HttpGet(*server, "/api/v1/positions/T9", kViewerToken);
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 404);

  // The whole track equals gRPC's, then windows by Unix ns and by RFC 3339.
  httplib::Result track = HttpGet(*server, "/api/v1/positions/T1/track", kViewerToken);
  ASSERT_TRUE(track);
  ASSERT_EQ(track->status, 200);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(
      Parse<v1::GetTrackResponse>(track->body), shown));
  const int n = grpc_track.positions_size();
  const int64_t from_ns = grpc_track.positions(n / 4).time_ns();
  const int64_t to_ns = grpc_track.positions(3 * n / 4).time_ns();
  auto expected = [&](int64_t from, int64_t to) {
    int count = 0;
    for (const v1::TagPosition& p : grpc_track.positions()) {
      count += p.time_ns() >= from && p.time_ns() < to;  // `to` is exclusive
    }
    return count;
  };
  const absl::Time from_time = absl::FromUnixNanos(from_ns);
  const absl::Time to_time = absl::FromUnixNanos(to_ns);
  struct Window {
    std::string query;
    int64_t from, to;
  };
  for (const Window& w : std::vector<Window>{
           {absl::StrCat("from=", from_ns, "&to=", to_ns), from_ns, to_ns},
           {absl::StrCat("from=", from_ns), from_ns, INT64_MAX},
           // RFC 3339 in UTC with nanoseconds, and in another zone: the same instants.
           {absl::StrCat(
                "from=", absl::FormatTime(absl::RFC3339_full, from_time, absl::UTCTimeZone()),
                "&to=",
                absl::FormatTime(absl::RFC3339_full, to_time, absl::FixedTimeZone(2 * 3600))),
            from_ns, to_ns},
       }) {
    SCOPED_TRACE(w.query);
    httplib::Result r = HttpGet(*server, "/api/v1/positions/T1/track?" + w.query, kViewerToken);
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    const v1::GetTrackResponse windowed = Parse<v1::GetTrackResponse>(r->body);
    EXPECT_EQ(windowed.positions_size(), expected(w.from, w.to));
    EXPECT_GT(windowed.positions_size(), 0);
    EXPECT_LT(windowed.positions_size(), n);
    for (const v1::TagPosition& p : windowed.positions()) {
      EXPECT_GE(p.time_ns(), w.from);
      EXPECT_LT(p.time_ns(), w.to);
    }
  }
  httplib::Result limited = HttpGet(*server, "/api/v1/positions/T1/track?limit=5", kViewerToken);
  ASSERT_TRUE(limited);
  EXPECT_EQ(Parse<v1::GetTrackResponse>(limited->body).positions_size(), 5);
}

TEST(HttpApiTest, StartRefusesBadListenersNamingTheFlag) {
  test::TempDir dir("http-start");
  struct Case {
    std::string listen;
    bool allow_insecure;
    std::string says;
  };
  for (const Case& c : std::vector<Case>{
           {"127.0.0.1:99999", false, "--http-listen '127.0.0.1:99999' is not accepted"},
           {"0.0.0.0:0", false, "--http-listen '0.0.0.0:0' is not a loopback address"},
       }) {
    ServerConfig config = test::WithHttp();
    config.listen = "127.0.0.1:0";
    config.store.path = (dir.path() / "uwb.db").string();
    config.http.listen = c.listen;
    config.allow_insecure_remote = c.allow_insecure;
    absl::StatusOr<std::unique_ptr<UwbServer>> server = UwbServer::Start(config);
    ASSERT_FALSE(server.ok()) << c.listen;
    EXPECT_NE(server.status().message().find(c.says), std::string::npos)
        << server.status().message();
  }
  // A port in use: the kernel's reason.
  auto first = test::StartServer(dir, test::WithHttp());
  ASSERT_NE(first, nullptr);
  test::TempDir other("http-start-2");
  ServerConfig config = test::WithHttp();
  config.http.listen = absl::StrCat("127.0.0.1:", first->http_port());
  config.listen = "127.0.0.1:0";
  config.store.path = (other.path() / "uwb.db").string();
  absl::StatusOr<std::unique_ptr<UwbServer>> second = UwbServer::Start(config);
  ASSERT_FALSE(second.ok());
  EXPECT_NE(second.status().message().find("address already in use"), std::string::npos)
      << second.status().message();
}

}  // namespace
}  // namespace uwb
