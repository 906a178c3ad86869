// uwbctl as an integrator meets it (issue 11), every case the real binary against a real
// uwb-server child: one vocabulary in JSON, one JSON object per line, JSON errors on stderr,
// exit codes 0/1/2/3, times as RFC 3339 and durations, devices update/import that keep what they
// are not told, checks that name the culprit (NOPE, the threshold, "ingest first"), natural
// order, --token-file, the TLS hint, the server's log events.
#include <signal.h>
#include <sys/stat.h>

#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/calibration_request.h"
#include "client/cli_json.h"
#include "gmock/gmock.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/create_channel.h"
#include "gtest/gtest.h"
#include "tests/cli/cli_process.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/fleet.pb.h"
#include "uwb/v1/positioning.pb.h"

namespace uwb::test {
namespace {

using std::chrono::seconds;
using ::testing::AllOf;
using ::testing::ContainsRegex;
using ::testing::HasSubstr;
using ::testing::Not;

using test::kTimeout;

std::vector<std::string> Lines(const std::string& text) {
  return absl::StrSplit(text, '\n', absl::SkipEmpty());
}

// A JSON object (any shape), or a failed test.
google::protobuf::Struct Object(const std::string& line) {
  google::protobuf::Struct s;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(line, &s).ok()) << "not JSON: " << line;
  return s;
}

std::string Field(const google::protobuf::Struct& s, const std::string& key) {
  auto it = s.fields().find(key);
  if (it == s.fields().end()) return "<absent>";
  const google::protobuf::Value& v = it->second;
  if (v.has_string_value()) return v.string_value();
  if (v.has_number_value()) return std::to_string(static_cast<int64_t>(v.number_value()));
  if (v.has_bool_value()) return v.bool_value() ? "true" : "false";
  if (v.has_struct_value()) return "<object>";
  return "<other>";
}

void Write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

class UwbctlCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempFolder();
    server_ =
        new ServerChild({"--insecure-no-auth", "--db", dir_->File("db/uwb.db")}, *dir_, "server");
    // A jig log: A0..A2 and T0 at 2 m, 100 exchanges per pair, ingested once for every test.
    jig_ = dir_->File("jig.csv");
    RunResult sim = RunBinary(UWB_SIM_BINARY,
                              {"jig", "--devices", "4", "--samples", "100", "--gateway", "jig",
                               "--out", jig_, "--truth", dir_->File("jig.json")},
                              kTimeout, *dir_);
    ASSERT_EQ(sim.exit_code, 0) << sim.err;
    ASSERT_GT(server_->port(), 0) << server_->Log();
    RunResult ingest = Ctl({"ingest", jig_});
    ASSERT_EQ(ingest.exit_code, 0) << ingest.err;
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }

  static RunResult Ctl(std::vector<std::string> args) {
    args.insert(args.begin(), {"--server", server_->address()});
    return RunBinary(UWBCTL_BINARY, args, kTimeout, *dir_);
  }

  static TempFolder* dir_;
  static ServerChild* server_;
  static std::string jig_;
};

TempFolder* UwbctlCliTest::dir_ = nullptr;
ServerChild* UwbctlCliTest::server_ = nullptr;
std::string UwbctlCliTest::jig_;

// --- One vocabulary -------------------------------------------------------------------------

TEST_F(UwbctlCliTest, DeviceJsonSaysDelayTicksAndRoleInTheCliWordsAndTakesBothForms) {
  RunResult r = Ctl({"--json", "devices", "add", "V1", "--role", "DEVICE_ROLE_ANCHOR", "--position",
                     "1,2,0", "--delay-ticks", "32880"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  v1::Device d;
  ASSERT_TRUE(client::FromCliJson(r.out, &d).ok()) << r.out;
  EXPECT_EQ(d.delay_ticks(), 32880);
  const google::protobuf::Struct json = Object(r.out);
  EXPECT_EQ(Field(json, "role"), "anchor");
  EXPECT_EQ(Field(json, "delay_ticks"), "32880");
  EXPECT_THAT(r.out, Not(HasSubstr("antenna_delay_ticks")));
  EXPECT_THAT(r.out, Not(HasSubstr("DEVICE_ROLE")));
  r = Ctl({"devices", "list", "--role", "anchor"});
  EXPECT_THAT(r.out, HasSubstr("DELAY (ticks)"));
  EXPECT_THAT(r.out, HasSubstr("32880.00"));
}

TEST_F(UwbctlCliTest, JobJsonHasParametersAsAnObjectPercentAndRegisterNames) {
  RunResult r = Ctl({"--json", "calibrate", "--method", "best", "--reference", "jig:2", "--wait"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> lines = Lines(r.out);
  ASSERT_FALSE(lines.empty());
  for (const std::string& line : lines) {
    v1::CalibrationJob job;  // every line (NDJSON) is a whole job
    EXPECT_TRUE(client::FromCliJson(line, &job).ok()) << line;
  }
  const google::protobuf::Struct job = Object(lines.back());
  EXPECT_EQ(Field(job, "status"), "succeeded");
  EXPECT_EQ(Field(job, "verdict"), "good");
  EXPECT_EQ(Field(job, "progress_percent"), "100");
  ASSERT_EQ(Field(job, "parameters"), "<object>") << lines.back();
  const google::protobuf::Struct& parameters = job.fields().at("parameters").struct_value();
  ASSERT_EQ(Field(parameters, "reference"), "<object>") << lines.back();
  EXPECT_EQ(Field(parameters.fields().at("reference").struct_value(), "jig_distance_m"), "2");
  EXPECT_EQ(Field(job, "method"), "best");
  EXPECT_THAT(lines.back(), HasSubstr("\"tx_antenna_delay_ticks\":"));
  EXPECT_THAT(lines.back(), HasSubstr("\"rx_antenna_delay_ticks\":"));
  EXPECT_THAT(lines.back(), Not(HasSubstr("register_value")));
  const std::string id = Field(job, "job_id");

  ASSERT_EQ(Ctl({"calibration", "activate", id}).exit_code, 0);
  r = Ctl({"--json", "calibration", "config"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  v1::GetDeviceConfigResponse config;
  ASSERT_TRUE(client::FromCliJson(r.out, &config).ok()) << r.out;
  ASSERT_GT(config.devices_size(), 0);
  EXPECT_EQ(config.devices(0).tx_antenna_delay_ticks(),
            static_cast<uint32_t>(std::lround(config.devices(0).delay_ticks() / 2)));
  EXPECT_THAT(r.out, HasSubstr("\"delay_ticks\":"));
  r = Ctl({"calibration", "config"});
  EXPECT_THAT(r.out,
              AllOf(HasSubstr("TX_ANT_DLY"), HasSubstr("RX_ANT_DLY"), HasSubstr("DELAY (ticks)")));
  // The table says succeeded like the JSON, and shows the percentage the JSON carries.
  r = Ctl({"calibration", "list"});
  EXPECT_THAT(r.out, AllOf(HasSubstr("succeeded"), HasSubstr("100%")));
}

TEST_F(UwbctlCliTest, IngestSaysAcceptedInTextAndJson) {
  RunResult r = Ctl({"--json", "ingest", jig_});  // all duplicates by now
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const google::protobuf::Struct s = Object(r.out);
  EXPECT_EQ(Field(s, "accepted"), "0");
  EXPECT_EQ(Field(s, "duplicates"), "600");  // 6 pairs x 100
  r = Ctl({"ingest", jig_});
  EXPECT_THAT(r.out, HasSubstr("0 accepted (newly stored), 600 duplicates"));
}

// --- Streams: NDJSON, progress lines off a terminal ---------------------------------------

TEST_F(UwbctlCliTest, CalibrateWaitPrintsOneProgressLinePerStepOffATerminal) {
  RunResult r = Ctl({"calibrate", "--method", "paper", "--reference", "jig:2", "--wait"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err.find('\r'), std::string::npos) << r.err;
  const std::vector<std::string> lines = Lines(r.err);
  ASSERT_FALSE(lines.empty());
  for (const std::string& line : lines) EXPECT_THAT(line, HasSubstr("job ")) << r.err;
  EXPECT_THAT(lines.back(), AllOf(HasSubstr("succeeded"), HasSubstr("100%")));
}

// --- Times ----------------------------------------------------------------------------------

TEST_F(UwbctlCliTest, TimesAreRfc3339OrDurationsOnInputAndHumanInTables) {
  // The jig log's times are the simulator's (2024): --since 1m leaves no sample, and the job
  // says why and what to do.
  RunResult r =
      Ctl({"calibrate", "--method", "best", "--reference", "jig:2", "--since", "1m", "--wait"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err,
              AllOf(HasSubstr("no usable samples stored from 20"), HasSubstr("ingest first")));
  r = Ctl({"calibrate", "--method", "best", "--reference", "jig:2", "--from", "2000-01-01T00:00Z",
           "--to", "2100-01-01", "--wait"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  r = Ctl({"calibrate", "--method", "best", "--reference", "jig:2", "--from", "yesterday"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("--from: 'yesterday' is not accepted; expected Unix ns"));
  r = Ctl({"calibrate", "--method", "best", "--reference", "jig:2", "--since", "-5m"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("--since: '-5m' is not accepted"));
  r = Ctl({"gateways", "list"});
  EXPECT_THAT(r.out, AllOf(HasSubstr("LAST SEEN (UTC)"), HasSubstr("jig"), HasSubstr("Z ")));
  EXPECT_THAT(Ctl({"--json", "gateways", "list"}).out, HasSubstr("\"last_seen_ns\":\""));
}

// --- Errors ---------------------------------------------------------------------------------

TEST_F(UwbctlCliTest, ErrorsWithJsonAreJsonOnStderr) {
  RunResult r = Ctl({"--json", "calibration", "show", "999"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "");
  const google::protobuf::Struct e = Object(r.err);
  EXPECT_EQ(Field(e, "code"), "NOT_FOUND");
  EXPECT_THAT(Field(e, "message"), HasSubstr("999"));
  EXPECT_EQ(Field(e, "exit_code"), "1");
  r = Ctl({"--json", "devices", "add", "X", "--role", "beacon"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(Field(Object(r.err), "code"), "INVALID_ARGUMENT");
  r = Ctl({"--json", "frobnicate"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(Field(Object(r.err), "message"), HasSubstr("unknown command 'frobnicate'"));
  r = Ctl({"--json", "health", "--bogus"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(Field(Object(r.err), "message"), HasSubstr("unknown flag --bogus"));
}

TEST_F(UwbctlCliTest, LocalUsageErrorsArePlainWordsAndServerErrorsNameTheCode) {
  RunResult r = Ctl({"devices", "add", "X", "--role", "beacon"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err, "uwbctl devices add: --role: 'beacon' is not accepted; use anchor or tag\n");
  r = Ctl({"devices", "add", "X"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("--role is required"));
  r = Ctl({"calibration", "show", "abc"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, Not(HasSubstr("INVALID_ARGUMENT")));
  r = Ctl({"devices", "rm", "NOPE"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("server: NOT_FOUND:"));
}

// --- Silent or misleading -------------------------------------------------------------------

TEST_F(UwbctlCliTest, DevicesUpdateChangesOnlyWhatIsGivenAndAddSaysSo) {
  ASSERT_EQ(Ctl({"devices", "add", "U1", "--role", "anchor", "--position", "1,2,3", "--delay-ticks",
                 "32900"})
                .exit_code,
            0);
  RunResult r = Ctl({"devices", "add", "U1", "--role", "anchor"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("uwbctl devices update U1"));
  r = Ctl({"--json", "devices", "update", "U1", "--delay-ticks", "32950"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  v1::Device d;
  ASSERT_TRUE(client::FromCliJson(r.out, &d).ok());
  EXPECT_EQ(d.delay_ticks(), 32950);
  EXPECT_EQ(d.position().z_m(), 3);  // kept
  EXPECT_EQ(d.role(), v1::DEVICE_ROLE_ANCHOR);
  EXPECT_EQ(Ctl({"devices", "update", "U1"}).exit_code, 2);
  r = Ctl({"devices", "update", "NOPE", "--delay-ticks", "1"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("NOT_FOUND"));
}

TEST_F(UwbctlCliTest, ImportReadsTheDelayColumnAndNeverClearsWhatTheFileOmits) {
  ASSERT_EQ(Ctl({"devices", "add", "I1", "--role", "anchor", "--position", "5,6,2", "--delay-ticks",
                 "32800"})
                .exit_code,
            0);
  const std::string fleet = dir_->File("import.csv");
  // I1: no position, no delay in the file -> both kept; I2: new, with a delay.
  Write(fleet, "id,role,x_m,y_m,z_m,delay_ticks\nI1,anchor,,,,\nI2,anchor,1,1,2,32890\n");
  RunResult r = Ctl({"devices", "import", fleet});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("1 devices created, 1 updated"));
  r = Ctl({"--json", "devices", "list"});
  v1::ListDevicesResponse list;
  ASSERT_TRUE(client::FromCliJson(r.out, &list).ok()) << r.out;
  std::map<std::string, v1::Device> by_id;
  for (const v1::Device& d : list.devices()) by_id[d.id()] = d;
  EXPECT_EQ(by_id["I1"].delay_ticks(), 32800);
  EXPECT_EQ(by_id["I1"].position().x_m(), 5);
  EXPECT_EQ(by_id["I2"].delay_ticks(), 32890);
  // A file that states a new delay changes it.
  Write(fleet, "id,role,delay_ticks\nI1,anchor,32810\n");
  ASSERT_EQ(Ctl({"devices", "import", fleet}).exit_code, 0);
  r = Ctl({"--json", "devices", "list"});
  ASSERT_TRUE(client::FromCliJson(r.out, &list).ok());
  for (const v1::Device& d : list.devices()) {
    if (d.id() == "I1") {
      EXPECT_EQ(d.delay_ticks(), 32810);
      EXPECT_EQ(d.position().y_m(), 6);
    }
  }
}

TEST_F(UwbctlCliTest, IngestWithRejectedOrUnreadableLinesExitsThree) {
  const std::string log = dir_->File("bad.csv");
  // Line 2 is fine; line 3 has initiator == responder (rejected by the server); line 4 is
  // unreadable (a timestamp that is not a number).
  std::istringstream in(ReadFile(jig_));
  std::string header, first;
  std::getline(in, header);
  std::getline(in, first);
  std::vector<std::string> f = absl::StrSplit(first, ',');
  std::vector<std::string> h = absl::StrSplit(header, ',');
  std::vector<std::string> same = f, garbled = f;
  for (size_t k = 0; k < h.size(); ++k) {
    if (h[k] == "responder") same[k] = f[std::find(h.begin(), h.end(), "initiator") - h.begin()];
    if (h[k] == "poll_tx") garbled[k] = "twelve";
    if (h[k] == "seq") {
      same[k] = "900001";
      garbled[k] = "900002";
    }
  }
  Write(log, header + "\n" + first + "\n" + absl::StrJoin(same, ",") + "\n" +
                 absl::StrJoin(garbled, ",") + "\n");
  RunResult r = Ctl({"ingest", log, "--gateway", "bad-gw"});
  EXPECT_EQ(r.exit_code, 3) << r.out << r.err;
  EXPECT_THAT(r.out, HasSubstr("1 rejected, 1 unreadable lines"));
  EXPECT_THAT(r.err, AllOf(HasSubstr("rejected: line 3"), HasSubstr("unreadable:")));
  r = Ctl({"--json", "ingest", log, "--gateway", "bad-gw"});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_EQ(Field(Object(r.out), "rejected"), "1");
  const std::vector<std::string> err = Lines(r.err);  // every line a JSON object, error last
  ASSERT_EQ(err.size(), 3u) << r.err;
  EXPECT_THAT(err[0], HasSubstr("\"unreadable\":\"line 4: poll_tx"));
  EXPECT_EQ(Field(Object(err[1]), "rejected"), "<object>");
  EXPECT_EQ(Field(Object(err[2]), "code"), "PARTIAL");
}

TEST_F(UwbctlCliTest, TrackOfAnUnknownTagIsNotFoundLikePositionsTag) {
  RunResult r = Ctl({"positions", "track", "NOPE"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("NOT_FOUND"));
  r = Ctl({"positions", "--tag", "NOPE"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("NOT_FOUND"));
}

TEST_F(UwbctlCliTest, CalibrateNamesTheUnknownDeviceAndTheThreshold) {
  RunResult r = Ctl(
      {"calibrate", "--method", "best", "--reference", "jig:2", "--devices", "A0,NOPE", "--wait"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("'NOPE' is not known"));
  EXPECT_THAT(r.err, Not(HasSubstr("'A0'")));
  r = Ctl(
      {"calibrate", "--method", "best", "--reference", "jig:2", "--min-samples", "5000", "--wait"});
  EXPECT_EQ(r.exit_code, 1);
  // The jig gave each pair 100 exchanges; a test sharing this server may have added one more.
  EXPECT_THAT(r.err, AllOf(HasSubstr("min_samples_per_pair = 5000"),
                           ContainsRegex("the most is 10[01]"), HasSubstr("--min-samples")));
}

TEST_F(UwbctlCliTest, ReferenceTextIsCheckedByUwbctlAndTheClientLibrary) {
  const struct {
    const char* spec;
    const char* says;
  } bad[] = {
      {"jig:0", "'jig:0' is not accepted"},         {"jig:99999", "'jig:99999' is not accepted"},
      {"jig:0x10", "'jig:0x10' is not accepted"},   {"jig:1e1", "'jig:1e1' is not accepted"},
      {"jig:2,jig:3", "jig given twice"},           {"surveyed,surveyed", "'surveyed' given twice"},
      {"jig:2,", "'' in 'jig:2,' is not accepted"}, {"lab", "'lab' in 'lab' is not accepted"}};
  for (const auto& c : bad) {
    RunResult r = Ctl({"calibrate", "--method", "best", "--reference", c.spec});
    EXPECT_EQ(r.exit_code, 2) << c.spec;
    EXPECT_THAT(r.err, HasSubstr(c.says)) << c.spec;
    // The text is uwbctl's; the client library refuses it the same way for any other client.
    const absl::Status s = client::CalibrationRequestFromWords("best", c.spec).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.spec;
    EXPECT_THAT(std::string(s.message()), HasSubstr(c.says)) << c.spec;
  }
  EXPECT_EQ(Ctl({"calibrate", "--method", "rough", "--reference", "jig:1.5"}).exit_code, 0);
}

TEST_F(UwbctlCliTest, TwoCoordinatesOnAThreeDimensionalSiteAreRefusedAndBareAnchorsWarned) {
  ASSERT_EQ(Ctl({"devices", "add", "H1", "--role", "anchor", "--position", "0,0,2.5"}).exit_code,
            0);
  RunResult r = Ctl({"devices", "add", "H2", "--role", "anchor", "--position", "1,2"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, AllOf(HasSubstr("'1,2' has no z"), HasSubstr("the site is 3D")));
  r = Ctl({"devices", "add", "H3", "--role", "anchor"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("warning: anchor H3 has no position"));
  EXPECT_EQ(Ctl({"devices", "add", "H4", "--role", "tag"}).err, "");
}

// --- Help and habits ------------------------------------------------------------------------

TEST_F(UwbctlCliTest, DevicesSortNaturally) {
  for (const char* id : {"N10", "N2", "N1"}) {
    ASSERT_EQ(Ctl({"devices", "add", id, "--role", "tag"}).exit_code, 0);
  }
  const std::string out = Ctl({"devices", "list", "--role", "tag"}).out;
  const size_t n1 = out.find("\nN1 "), n2 = out.find("\nN2 "), n10 = out.find("\nN10 ");
  ASSERT_NE(n10, std::string::npos) << out;
  EXPECT_LT(n1, n2);
  EXPECT_LT(n2, n10) << out;
}

TEST(UwbctlHelpTest, GroupsListTheirSubcommandsAndHelpExitsZero) {
  TempFolder dir;
  for (const std::vector<std::string>& args :
       std::vector<std::vector<std::string>>{{"devices", "--help"},
                                             {"calibration"},
                                             {"help", "positions"},
                                             {"-h"},
                                             {"devices", "add", "-h"}}) {
    RunResult r = RunBinary(UWBCTL_BINARY, args, kTimeout, dir);
    EXPECT_EQ(r.exit_code, 0) << args[0] << r.err;
    EXPECT_THAT(r.out, HasSubstr("usage: uwbctl")) << args[0];
  }
  RunResult r = RunBinary(UWBCTL_BINARY, {"devices", "--help"}, kTimeout, dir);
  EXPECT_THAT(r.out, AllOf(HasSubstr("devices add"), HasSubstr("devices update"),
                           HasSubstr("devices import"), HasSubstr("devices rm")));
  r = RunBinary(UWBCTL_BINARY, {"calibration"}, kTimeout, dir);
  EXPECT_THAT(r.out, AllOf(HasSubstr("calibration show"), HasSubstr("calibration config")));
  r = RunBinary(UWBCTL_BINARY, {"calibration", "bogus"}, kTimeout, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("unknown subcommand 'bogus'"));
  r = RunBinary(UWBCTL_BINARY, {"frobnicate"}, kTimeout, dir);
  EXPECT_EQ(r.exit_code, 2);
}

TEST(UwbctlTokenFileTest, TokenFromAFileAndClearErrors) {
  TempFolder dir;
  const std::string tokens = dir.File("tokens.txt");
  Write(tokens, "operator 0123456789abcdef0123 ops\n");
  chmod(tokens.c_str(), 0600);
  ServerChild server({"--auth-tokens", tokens, "--db", dir.File("db/uwb.db")}, dir, "server");
  ASSERT_GT(server.port(), 0) << server.Log();
  const std::string token = dir.File("token");
  Write(token, "  0123456789abcdef0123\n");
  chmod(token.c_str(), 0600);
  RunResult r = RunBinary(UWBCTL_BINARY,
                          {"--server", server.address(), "--token-file", token, "devices", "list"},
                          kTimeout, dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  r = RunBinary(
      UWBCTL_BINARY,
      {"--server", server.address(), "--token-file", dir.File("missing"), "devices", "list"},
      kTimeout, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("--token-file: cannot read"));
  r = RunBinary(UWBCTL_BINARY, {"--server", server.address(), "devices", "list"}, kTimeout, dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("UNAUTHENTICATED"));
  // Failed authentications are logged, rate limited: five in a burst, at most two lines.
  for (int k = 0; k < 4; ++k) {
    RunBinary(UWBCTL_BINARY, {"--server", server.address(), "devices", "list"}, kTimeout, dir);
  }
  const std::string log = server.Log();
  size_t lines = 0;
  for (size_t at = log.find("event=auth.failed"); at != std::string::npos;
       at = log.find("event=auth.failed", at + 1)) {
    ++lines;
  }
  EXPECT_GE(lines, 1u) << log;
  EXPECT_LE(lines, 2u) << log;
}

TEST(UwbctlTlsTest, PlaintextAgainstTlsSaysToPassTlsCaAndGrpcLogsAreLogfmt) {
  TempFolder dir;
  const std::string cert = dir.File("cert.pem"), key = dir.File("key.pem");
  const std::string command =
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost -addext "
      "subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout " +
      key + " -out " + cert + " 2>/dev/null";
  ASSERT_EQ(std::system(command.c_str()), 0);
  ServerChild server(
      {"--insecure-no-auth", "--tls-cert", cert, "--tls-key", key, "--db", dir.File("db/uwb.db")},
      dir, "server");
  ASSERT_GT(server.port(), 0) << server.Log();
  RunResult r = RunBinary(UWBCTL_BINARY, {"--server", server.address(), "health"}, kTimeout, dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, AllOf(HasSubstr("UNAVAILABLE"), HasSubstr("--tls-ca")));
  r = RunBinary(
      UWBCTL_BINARY,
      {"--server", server.address(), "--tls-ca", cert, "--tls-server-name", "localhost", "health"},
      kTimeout, dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  // The handshake failure gRPC logged on the server is a logfmt line like ours.
  const std::string log = server.Log();
  for (const std::string& line : Lines(log)) EXPECT_EQ(line.rfind("ts=", 0), 0u) << line;
  EXPECT_THAT(log, HasSubstr("event=grpc.log"));
}

TEST(UwbctlWatchTest, WatchWithJsonIsOneTagPositionPerLine) {
  TempFolder dir;
  // A small surveyed site: 5 anchors, one tag walking 3 s.
  RunResult sim =
      RunBinary(UWB_SIM_BINARY,
                {"site", "--anchors", "5", "--tags", "1", "--duration", "3", "--anchor-samples",
                 "0", "--out", dir.File("tags.csv"), "--fleet", dir.File("fleet.csv")},
                kTimeout, dir);
  ASSERT_EQ(sim.exit_code, 0) << sim.err;
  ServerChild server({"--insecure-no-auth", "--db", dir.File("db/uwb.db"), "--log-level", "debug"},
                     dir, "server");
  ASSERT_GT(server.port(), 0) << server.Log();
  const auto ctl = [&](std::vector<std::string> args, seconds timeout) {
    args.insert(args.begin(), {"--server", server.address()});
    return RunBinary(UWBCTL_BINARY, args, timeout, dir);
  };
  ASSERT_EQ(ctl({"devices", "import", dir.File("fleet.csv")}, kTimeout).exit_code, 0);
  RunResult watch;
  std::thread watcher([&] {
    watch = ctl({"--json", "positions", "watch", "--count", "5"}, kTimeout);
  });
  // Fixes are sent to a watch from when it opens: the ingest waits for it.
  EXPECT_TRUE(server.WaitForLog("event=positions.watch_started")) << server.Log();
  RunResult ingest = ctl({"ingest", dir.File("tags.csv")}, kTimeout);
  watcher.join();
  ASSERT_EQ(ingest.exit_code, 0) << ingest.err;
  ASSERT_EQ(watch.exit_code, 0) << watch.err;
  const std::vector<std::string> lines = Lines(watch.out);
  ASSERT_EQ(lines.size(), 5u) << watch.out;
  for (const std::string& line : lines) {
    v1::TagPosition p;
    ASSERT_TRUE(client::FromCliJson(line, &p).ok()) << line;
    EXPECT_EQ(p.tag_id(), "T0");
    EXPECT_GT(p.time_ns(), 0);
    EXPECT_THAT(Field(Object(line), "quality"),
                ::testing::AnyOf("good", "suspect", "outside_site"));
  }
  // The table shows the fix's time as UTC, the JSON keeps ns.
  RunResult table = ctl({"positions", "track", "T0", "--limit", "1"}, kTimeout);
  EXPECT_THAT(table.out, AllOf(HasSubstr("TIME (UTC)"), HasSubstr("Z ")));
}

TEST(UwbctlWatchTest, WatchExitsNonZeroWithAMessageWhenTheServerGoesAway) {
  TempFolder dir;
  ServerChild server({"--insecure-no-auth", "--db", dir.File("db/uwb.db"), "--log-level", "debug"},
                     dir, "server");
  ASSERT_GT(server.port(), 0) << server.Log();
  RunResult watch;
  std::thread watcher([&] {
    watch = RunBinary(UWBCTL_BINARY, {"--server", server.address(), "positions", "watch"}, kTimeout,
                      dir);
  });
  // Stop the server once the watch is open.
  EXPECT_TRUE(server.WaitForLog("event=positions.watch_started")) << server.Log();
  EXPECT_EQ(server.Stop(SIGTERM), 0);
  watcher.join();
  EXPECT_FALSE(watch.timed_out);
  EXPECT_EQ(watch.exit_code, 1) << watch.err;
  EXPECT_THAT(watch.err,
              AllOf(HasSubstr("uwbctl positions watch: server:"), HasSubstr("UNAVAILABLE")));
}

}  // namespace
}  // namespace uwb::test
