// The three binaries' shared habits (issue 11), run for real: -h and --version everywhere, one
// exit-code rule, uwb-sim's gateway and check-positions never silent, the server's log events,
// and the README listing exactly the flags each --help shows.
#include <fstream>
#include <regex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/cli/cli_process.h"

namespace uwb::test {
namespace {

using std::chrono::seconds;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

const char* const kBinaries[] = {UWB_SERVER_BINARY, UWBCTL_BINARY, UWB_SIM_BINARY};

TEST(ToolsCliTest, EveryBinaryHasDashHAndVersionWithTheGitRevision) {
  TempFolder dir;
  for (const char* binary : kBinaries) {
    RunResult r = RunBinary(binary, {"-h"}, kTimeout, dir);
    EXPECT_EQ(r.exit_code, 0) << binary << r.err;
    EXPECT_THAT(r.out, HasSubstr("usage: ")) << binary;
    r = RunBinary(binary, {"--version"}, kTimeout, dir);
    EXPECT_EQ(r.exit_code, 0) << binary << r.err;
    EXPECT_TRUE(
        std::regex_search(r.out, std::regex(R"(^uwb[-a-z]* [0-9]+\.[0-9]+\.[0-9]+ \(git )")))
        << binary << ": " << r.out;
  }
}

TEST(ToolsCliTest, UsageErrorsExitTwoOnEveryBinary) {
  TempFolder dir;
  const struct {
    const char* binary;
    std::vector<std::string> args;
    const char* says;
  } cases[] = {
      {UWB_SERVER_BINARY, {"--bogus"}, "unknown flag --bogus"},
      {UWB_SERVER_BINARY, {"--insecure-no-auth", "--log-level", "chatty"}, "--log-level: 'chatty'"},
      // Issue 25: a control character reached the MQTT library, which refused it (exit 1).
      {UWB_SERVER_BINARY,
       {"--insecure-no-auth", "--mqtt-url", "mqtt://127.0.0.1:1", "--mqtt-site", "t\x01"},
       "--mqtt-site: 't\\u{1}' is not accepted (a control character at byte 1)"},
      {UWBCTL_BINARY, {"health", "--bogus"}, "unknown flag --bogus"},
      {UWBCTL_BINARY, {"devices", "add", "X", "--role", "beacon"}, "'beacon' is not accepted"},
      {UWB_SIM_BINARY, {"jig", "--bogus"}, "unknown flag --bogus"},
      {UWB_SIM_BINARY, {"jig", "--devices", "1", "--out", "x.csv"}, "--devices: '1'"},
      {UWB_SIM_BINARY, {"frobnicate"}, "unknown command"},
  };
  for (const auto& c : cases) {
    RunResult r = RunBinary(c.binary, c.args, kTimeout, dir);
    EXPECT_EQ(r.exit_code, 2) << c.binary << " " << c.args[0] << ": " << r.err;
    EXPECT_THAT(r.err, HasSubstr(c.says)) << c.binary;
    EXPECT_THAT(r.err, Not(HasSubstr("INVALID_ARGUMENT"))) << c.binary;
  }
  // Runtime failures are 1: uwb-server on a database path it cannot create.
  std::ofstream(dir.File("file")) << "x";
  RunResult r =
      RunBinary(UWB_SERVER_BINARY,
                {"--insecure-no-auth", "--listen", "127.0.0.1:0", "--db", dir.File("file/uwb.db")},
                kTimeout, dir);
  EXPECT_EQ(r.exit_code, 1) << r.err;
}

TEST(ToolsCliTest, SimGatewayPrintsALinePerFailedAttemptAndTakesTlsServerName) {
  TempFolder dir;
  // Nothing listens on port 1: the gateway says so at every attempt, and gives up after the
  // third reconnect.
  RunResult r = RunBinary(
      UWB_SIM_BINARY,
      {"gateway", "--server", "127.0.0.1:1", "--anchors", "4", "--tags", "0", "--anchor-samples",
       "5", "--tls-server-name", "uwb.example", "--max-reconnects", "3"},
      kTimeout, dir);
  EXPECT_FALSE(r.timed_out) << r.err;
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_THAT(r.err, HasSubstr("streaming 30 samples to 127.0.0.1:1"));
  size_t retries = 0;
  for (const std::string& line : std::vector<std::string>(absl::StrSplit(r.err, '\n'))) {
    retries += line.find("retry ") != std::string::npos;
  }
  EXPECT_GE(retries, 3u) << r.err;
}

TEST(ToolsCliTest, SimGatewayWithEverySampleRejectedExitsThreeAndTheServerWarns) {
  TempFolder dir;
  // Unregistered devices rejected: a gateway whose fleet nobody registered stores nothing.
  ServerChild server(
      {"--insecure-no-auth", "--unknown-devices", "reject", "--db", dir.File("db/uwb.db")}, dir,
      "server");
  ASSERT_GT(server.port(), 0) << server.Log();
  RunResult r = RunBinary(UWB_SIM_BINARY,
                          {"gateway", "--server", server.address(), "--anchors", "4", "--tags", "0",
                           "--anchor-samples", "5", "--rate", "0", "--gateway", "gw-r"},
                          kTimeout, dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_THAT(r.err, AllOf(HasSubstr("0 accepted (newly stored), 0 duplicates, 30 rejected"),
                           HasSubstr("30 samples were rejected")));
  EXPECT_TRUE(std::regex_search(server.Log(),
                                std::regex(R"(level=warn event=ingest\.stream_end gateway=gw-r .*)"
                                           R"(rejected=30 .*note="every sample was rejected")")))
      << server.Log();
}

TEST(ToolsCliTest, CheckPositionsRefusesATruthOfAnotherRun) {
  TempFolder dir;
  RunResult sim =
      RunBinary(UWB_SIM_BINARY,
                {"site", "--anchors", "4", "--tags", "1", "--duration", "2", "--anchor-samples",
                 "0", "--out", dir.File("s.csv"), "--truth", dir.File("t.json")},
                kTimeout, dir);
  ASSERT_EQ(sim.exit_code, 0) << sim.err;
  // One fix of T0 a year after the simulated walk.
  std::ofstream(dir.File("track.json"))
      << R"({"positions":[{"tag_id":"T0","time_ns":"1900000000000000000",)"
      << R"("position":{"x_m":1,"y_m":1,"z_m":0},"quality":"good"}]})"
      << "\n";
  RunResult r = RunBinary(
      UWB_SIM_BINARY, {"check-positions", "--truth", dir.File("t.json"), dir.File("track.json")},
      kTimeout, dir);
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_THAT(r.err, AllOf(HasSubstr("1 of 1 fixes of T0 lie outside the truth's time span"),
                           HasSubstr("another run")));
  EXPECT_THAT(r.out, Not(HasSubstr("median")));
}

TEST(ToolsCliTest, ServerLogsStreamsReferencesAndDebugDetail) {
  TempFolder dir;
  RunResult sim = RunBinary(
      UWB_SIM_BINARY, {"jig", "--devices", "3", "--samples", "30", "--out", dir.File("j.csv")},
      kTimeout, dir);
  ASSERT_EQ(sim.exit_code, 0) << sim.err;
  ServerChild server({"--insecure-no-auth", "--db", dir.File("db/uwb.db"), "--log-level", "debug"},
                     dir, "server");
  ASSERT_GT(server.port(), 0) << server.Log();
  const auto ctl = [&](std::vector<std::string> args) {
    args.insert(args.begin(), {"--server", server.address()});
    return RunBinary(UWBCTL_BINARY, args, kTimeout, dir);
  };
  ASSERT_EQ(ctl({"ingest", dir.File("j.csv"), "--gateway", "gw-a"}).exit_code, 0);
  ASSERT_EQ(ctl({"ingest", dir.File("j.csv"), "--gateway", "gw-a"}).exit_code, 0);  // resend
  ASSERT_EQ(ctl({"calibrate", "--method", "rough", "--reference", "jig:2", "--wait"}).exit_code, 0);
  const std::string log = server.Log();
  EXPECT_TRUE(std::regex_search(
      log, std::regex(R"(level=info event=ingest\.stream_start gateway=gw-a by=\S+ peer=\S+)")))
      << log;
  EXPECT_TRUE(std::regex_search(log, std::regex(R"(level=debug event=ingest\.batch gateway=gw-a)")))
      << log;
  // The resend stored nothing new: warned, saying why.
  EXPECT_TRUE(std::regex_search(
      log, std::regex(R"(level=warn event=ingest\.stream_end gateway=gw-a .*accepted=0 )"
                      R"(duplicates=90 .*note="every sample was a duplicate)")))
      << log;
  EXPECT_THAT(log, HasSubstr("event=calibration.queued job=1 method=rough reference=\"jig 2 m\""));

  // At the default level the per-batch lines are not written.
  ServerChild quiet({"--insecure-no-auth", "--db", dir.File("db2/uwb.db")}, dir, "quiet");
  ASSERT_GT(quiet.port(), 0) << quiet.Log();
  ASSERT_EQ(RunBinary(UWBCTL_BINARY, {"--server", quiet.address(), "ingest", dir.File("j.csv")},
                      kTimeout, dir)
                .exit_code,
            0);
  EXPECT_THAT(quiet.Log(),
              AllOf(HasSubstr("event=ingest.stream_start"), Not(HasSubstr("event=ingest.batch"))));
}

// --- The README lists exactly the flags of every --help ------------------------------------

std::set<std::string> FlagsIn(const std::string& text) {
  std::set<std::string> flags;
  const std::regex flag(R"((^|[^A-Za-z0-9_-])(--[a-z0-9][a-z0-9-]*))");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), flag); it != std::sregex_iterator();
       ++it) {
    flags.insert((*it)[2]);
  }
  return flags;
}

// The README section "## TITLE" up to the next "## ".
std::string Section(const std::string& readme, const std::string& title) {
  const size_t start = readme.find("\n## " + title + "\n");
  if (start == std::string::npos) return "";
  const size_t end = readme.find("\n## ", start + 1);
  return readme.substr(start, end == std::string::npos ? std::string::npos : end - start);
}

std::set<std::string> HelpFlags(const char* binary,
                                const std::vector<std::vector<std::string>>& runs,
                                TempFolder& dir) {
  std::set<std::string> flags;
  for (const std::vector<std::string>& args : runs) {
    RunResult r = RunBinary(binary, args, kTimeout, dir);
    EXPECT_EQ(r.exit_code, 0) << binary << " " << absl::StrJoin(args, " ") << r.err;
    // Only the flag table lines ("  --name VALUE  help"), not flags named inside help texts.
    for (const std::string& line : std::vector<std::string>(absl::StrSplit(r.out, '\n'))) {
      if (line.rfind("  --", 0) == 0) flags.insert(line.substr(2, line.find(' ', 2) - 2));
    }
  }
  return flags;
}

TEST(ToolsCliTest, ReadmeListsExactlyTheFlagsOfEveryHelp) {
  TempFolder dir;
  std::ifstream in(README_PATH);
  const std::string readme((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ASSERT_FALSE(readme.empty()) << README_PATH;

  std::vector<std::vector<std::string>> ctl_runs = {{"--help"}};
  RunResult usage = RunBinary(UWBCTL_BINARY, {"--help"}, kTimeout, dir);
  const std::regex command_line(R"(^  ([a-z]+(?: [a-z]+)?) )");
  for (const std::string& line : std::vector<std::string>(absl::StrSplit(usage.out, '\n'))) {
    std::smatch m;
    if (std::regex_search(line, m, command_line) && line.rfind("  --", 0) != 0) {
      std::vector<std::string> run = absl::StrSplit(m[1].str(), ' ');
      run.push_back("--help");
      ctl_runs.push_back(run);
    }
  }
  ASSERT_GT(ctl_runs.size(), 10u) << usage.out;
  const struct {
    const char* binary;
    const char* section;
    std::vector<std::vector<std::string>> runs;
  } binaries[] = {
      {UWB_SERVER_BINARY, "uwb-server", {{"--help"}}},
      {UWBCTL_BINARY, "uwbctl", ctl_runs},
      {UWB_SIM_BINARY,
       "uwb-sim",
       {{"--help"},
        {"jig", "--help"},
        {"site", "--help"},
        {"gateway", "--help"},
        {"evaluate", "--help"},
        {"check-delays", "--help"},
        {"check-positions", "--help"}}},
  };
  for (const auto& b : binaries) {
    const std::set<std::string> help = HelpFlags(b.binary, b.runs, dir);
    const std::string section = Section(readme, b.section);
    ASSERT_FALSE(section.empty()) << "README has no section ## " << b.section;
    const std::set<std::string> documented = FlagsIn(section);
    for (const std::string& f : help) {
      EXPECT_TRUE(documented.count(f))
          << f << " (" << b.section << " --help) is not in README ## " << b.section;
    }
    for (const std::string& f : documented) {
      EXPECT_TRUE(help.count(f)) << f << " is in README ## " << b.section << " but no " << b.section
                                 << " --help shows it";
    }
  }
}

}  // namespace
}  // namespace uwb::test
