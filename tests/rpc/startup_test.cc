// uwb-server start-up as an operator sees it: the real binary as a child process, its exit code
// and its log lines. Refusals must name what is wrong before anything listens.
#include <signal.h>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/rpc/server_process.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

using std::chrono::seconds;
using testing::LinesWith;
using testing::ServerProcess;

constexpr char kStarted[] = "event=server.started";

std::vector<std::string> Args(const testing::TempDir& dir, const std::string& db,
                              const std::string& listen, std::vector<std::string> more = {}) {
  std::vector<std::string> args = {"--listen", listen, "--db", (dir.path() / db).string()};
  args.insert(args.end(), more.begin(), more.end());
  return args;
}

TEST(StartupTest, SecondServerOnTheSamePortIsRefused) {
  testing::TempDir dir("startup-port");
  const std::string listen = absl::StrCat("127.0.0.1:", testing::FreeLoopbackPort());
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
  testing::TempDir dir("startup-listen");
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
  testing::TempDir dir("startup-remote");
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

}  // namespace
}  // namespace uwb
