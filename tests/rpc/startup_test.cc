// uwb-server start-up as an operator sees it: the real binary as a child process, its exit code
// and its log lines. Refusals must name what is wrong before anything listens.
#include <signal.h>
#include <sys/stat.h>

#include <fstream>

#include "absl/strings/str_cat.h"
#include "client/connection.h"
#include "gtest/gtest.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"
#include "uwb/v1/fleet.grpc.pb.h"

namespace uwb {
namespace {

using std::chrono::seconds;
using test::LinesWith;
using test::ServerProcess;

constexpr char kStarted[] = "event=server.started";

std::vector<std::string> Args(const test::TempDir& dir, const std::string& db,
                              const std::string& listen, std::vector<std::string> more = {}) {
  std::vector<std::string> args = {"--listen", listen, "--db", (dir.path() / db).string()};
  args.insert(args.end(), more.begin(), more.end());
  return args;
}

TEST(StartupTest, SecondServerOnTheSamePortIsRefused) {
  test::TempDir dir("startup-port");
  const std::string listen = absl::StrCat("127.0.0.1:", test::FreeLoopbackPort());
  ServerProcess first(Args(dir, "a.db", listen, {"--insecure-no-auth"}), dir.path() / "a.log");
  ASSERT_TRUE(first.WaitForLog(kStarted, seconds(20))) << first.Log();

  // Another database, so only the port is shared.
  ServerProcess second(Args(dir, "b.db", listen, {"--insecure-no-auth"}), dir.path() / "b.log");
  const std::optional<int> code = second.WaitExit(seconds(20));
  ASSERT_TRUE(code.has_value()) << "the second server runs beside the first:\n" << second.Log();
  EXPECT_EQ(*code, 1);
  EXPECT_EQ(LinesWith(second.Log(), {"event=server.start_failed", listen, "address already in use"})
                .size(),
            1u)
      << second.Log();
  EXPECT_FALSE(first.WaitExit(std::chrono::milliseconds(0)).has_value()) << "the first runs on";
}

TEST(StartupTest, MalformedListenAddressIsAUsageErrorNamingTheFlag) {
  test::TempDir dir("startup-listen");
  // 70000 would wrap to 4464; an empty port would bind 443; no host, no port, unbracketed IPv6.
  for (const std::string listen :
       {"127.0.0.1:70000", "0.0.0.0:", ":50051", "127.0.0.1", "::1:50051", "[::1:50051"}) {
    ServerProcess server(Args(dir, "uwb.db", listen, {"--insecure-no-auth"}),
                         dir.path() / "listen.log");
    const std::optional<int> code = server.WaitExit(seconds(20));
    ASSERT_TRUE(code.has_value()) << listen << " was accepted:\n" << server.Log();
    EXPECT_EQ(*code, 2) << listen;
    const std::string log = server.Log();
    EXPECT_NE(log.find(absl::StrCat("--listen '", listen, "' is not accepted")), std::string::npos)
        << log;
    EXPECT_NE(log.find("port 0..65535"), std::string::npos) << log;
    EXPECT_FALSE(std::filesystem::exists(dir.path() / "uwb.db")) << "refused before the store";
  }
}

TEST(StartupTest, PlaintextOnANonLoopbackAddressNeedsAllowInsecureRemote) {
  test::TempDir dir("startup-remote");
  for (const std::string listen : {"0.0.0.0:0", "[::]:0"}) {
    ServerProcess refused(Args(dir, "uwb.db", listen, {"--insecure-no-auth"}),
                          dir.path() / "refused.log");
    const std::optional<int> code = refused.WaitExit(seconds(20));
    ASSERT_TRUE(code.has_value()) << listen << " served plaintext:\n" << refused.Log();
    EXPECT_EQ(*code, 1);
    EXPECT_EQ(LinesWith(refused.Log(), {"event=server.start_failed", "is not a loopback address",
                                        "--allow-insecure-remote"})
                  .size(),
              1u)
        << refused.Log();

    ServerProcess allowed(
        Args(dir, "uwb.db", listen, {"--insecure-no-auth", "--allow-insecure-remote"}),
        dir.path() / "allowed.log");
    ASSERT_TRUE(allowed.WaitForLog(kStarted, seconds(20))) << allowed.Log();
    EXPECT_EQ(LinesWith(allowed.Log(), {"level=warn", "event=server.insecure_remote"}).size(), 1u)
        << allowed.Log();
    EXPECT_EQ(allowed.Stop(SIGTERM), 0);
  }
  // Loopback in every spelling starts without the flag.
  for (const std::string listen : {"127.0.0.1:0", "127.1.2.3:0", "localhost:0", "[::1]:0"}) {
    ServerProcess loopback(Args(dir, "uwb.db", listen, {"--insecure-no-auth"}),
                           dir.path() / "loopback.log");
    ASSERT_TRUE(loopback.WaitForLog(kStarted, seconds(20))) << listen << "\n" << loopback.Log();
    EXPECT_EQ(LinesWith(loopback.Log(), {"event=server.insecure_remote"}).size(), 0u);
    EXPECT_EQ(loopback.Stop(SIGTERM), 0);
  }
}

std::string WriteTokens(const test::TempDir& dir, mode_t mode) {
  const std::string path = (dir.path() / "tokens").string();
  std::ofstream(path) << "operator operator-token-0123456789 ops\n";
  chmod(path.c_str(), mode);
  return path;
}

TEST(StartupTest, TokenFileReadableByOthersIsWarnedAbout) {
  test::TempDir dir("startup-tokens");
  const std::string listen = "127.0.0.1:0";
  for (const mode_t mode : {0644, 0640, 0600}) {
    const std::string tokens = WriteTokens(dir, mode);
    ServerProcess server(Args(dir, "uwb.db", listen, {"--auth-tokens", tokens}),
                         dir.path() / "tokens.log");
    ASSERT_TRUE(server.WaitForLog(kStarted, seconds(20))) << server.Log();
    const size_t expected = mode == 0600 ? 0 : 1;
    EXPECT_EQ(LinesWith(server.Log(),
                        {"level=warn", "event=auth.token_file_readable_by_others", "chmod 600"})
                  .size(),
              expected)
        << std::oct << mode << "\n"
        << server.Log();
    EXPECT_EQ(server.Stop(SIGTERM), 0);
  }
}

TEST(StartupTest, FailedAuthenticationsAreLoggedWithoutTheToken) {
  test::TempDir dir("startup-authlog");
  const int port = test::FreeLoopbackPort();
  ServerProcess server(Args(dir, "uwb.db", absl::StrCat("127.0.0.1:", port),
                            {"--auth-tokens", WriteTokens(dir, 0600)}),
                       dir.path() / "auth.log");
  ASSERT_TRUE(server.WaitForLog(kStarted, seconds(20))) << server.Log();

  const std::string wrong_token = "wrong-token-but-secret-42";
  constexpr int kCalls = 5;
  {  // the channel closes before the server stops, so it need not wait for it
    client::Connection c;
    c.server = absl::StrCat("127.0.0.1:", port);
    c.token = wrong_token;
    auto stub = v1::Fleet::NewStub(*client::MakeChannel(c));
    for (int k = 0; k < kCalls; ++k) {
      grpc::ClientContext context;
      client::AttachToken(c, context);
      v1::ListDevicesResponse response;
      ASSERT_EQ(stub->ListDevices(&context, {}, &response).error_code(),
                grpc::StatusCode::UNAUTHENTICATED);
    }
    grpc::ClientContext no_token;
    v1::ListDevicesResponse response;
    ASSERT_EQ(stub->ListDevices(&no_token, {}, &response).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  ASSERT_TRUE(server.WaitForLog("reason=unknown_token", seconds(20))) << server.Log();
  EXPECT_EQ(server.Stop(SIGTERM), 0);
  const std::string log = server.Log();
  const std::vector<std::string> lines = LinesWith(
      log, {"level=warn", "event=auth.failed",
            "peer=ipv4:127.0.0.1:", "method=/uwb.v1.Fleet/ListDevices", "reason=unknown_token"});
  // At most one line a second: how many appear depends on the machine's speed, but each call
  // is either a line or counted in the next one.
  EXPECT_GE(lines.size(), 1u) << log;
  EXPECT_LE(lines.size(), static_cast<size_t>(kCalls)) << log;
  EXPECT_EQ(LinesWith(log, {"event=auth.failed", "reason=no_credentials"}).size(), 1u) << log;
  EXPECT_EQ(log.find(wrong_token), std::string::npos) << "the token must never be logged";
}

}  // namespace
}  // namespace uwb
