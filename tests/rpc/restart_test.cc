// The server process is SIGKILLed in the middle of a gateway stream and restarted on the same
// address and database: after the client's resends, every sample is stored exactly once. And a
// second server process on a database already in use is refused.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <set>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "gtest/gtest.h"
#include "storage/store.h"
#include "tests/rpc/test_server.h"

namespace uwb {
namespace {

// `stderr_path`: where the child's stderr goes (empty: inherited).
pid_t StartServerProcess(int port, const std::string& db, const std::string& stderr_path = "") {
  const pid_t pid = fork();
  if (pid == 0) {
    if (!stderr_path.empty()) {
      const int fd = open(stderr_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
      if (fd < 0 || dup2(fd, STDERR_FILENO) < 0) _exit(126);
    }
    const std::string listen = absl::StrCat("127.0.0.1:", port);
    execl(UWB_SERVER_BINARY, "uwb-server", "--listen", listen.c_str(), "--db", db.c_str(),
          "--insecure-no-auth", "--log-level", "warn", static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

// Kills the child server when the test ends, however it ends (a failed ASSERT included), so no
// orphan keeps the port or the test runner's output pipe.
class ChildServer {
 public:
  ChildServer(int port, std::string db) : port_(port), db_(std::move(db)) { Start(); }
  ~ChildServer() { Kill(SIGKILL); }
  void Start() { pid_ = StartServerProcess(port_, db_); }
  pid_t pid() const { return pid_; }
  // Sends `signal` and reaps the child; returns its wait status.
  int Kill(int signal) {
    if (pid_ <= 0) return 0;
    kill(pid_, signal);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return status;
  }

 private:
  int port_;
  std::string db_;
  pid_t pid_ = -1;
};

bool WaitServing(int port) {
  client::Connection c;
  c.server = absl::StrCat("127.0.0.1:", port);
  auto stub = grpc::health::v1::Health::NewStub(*client::MakeChannel(c));
  grpc::ClientContext context;
  context.set_wait_for_ready(true);  // wait for the listener instead of failing fast
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  grpc::health::v1::HealthCheckResponse response;
  return stub->Check(&context, {}, &response).ok();
}

TEST(RestartTest, KilledServerLosesNothingAndDuplicatesNothing) {
  test::TempDir dir("restart");
  const std::string db = (dir.path() / "uwb.db").string();
  const int port = test::FreeLoopbackPort();
  ChildServer server(port, db);
  ASSERT_TRUE(WaitServing(port));

  sim::JigParams jig{.devices = 4, .distance_m = 2, .samples_per_pair = 5000};
  const std::vector<RangingSample> samples = sim::SimulateJig(jig, {}, {}, 12).samples;
  client::Connection connection;
  connection.server = absl::StrCat("127.0.0.1:", port);
  client::GatewayOptions options;
  options.gateway_id = "gw-restart";
  options.batch_size = 200;
  options.initial_backoff = std::chrono::milliseconds(50);
  options.max_reconnects = 100;
  client::GatewayStream stream(connection, options);

  std::thread sender([&] {
    for (size_t k = 0; k < samples.size(); ++k) {
      const absl::Status added = stream.Add(samples[k]);
      EXPECT_TRUE(added.ok()) << added;
      if (!added.ok()) return;
      if (k % 200 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(3));
    }
  });
  while (stream.totals().batches_acked < 20)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  server.Kill(SIGKILL);
  const int64_t acked_at_kill = stream.totals().samples_acked;
  EXPECT_LT(acked_at_kill, static_cast<int64_t>(samples.size())) << "killed too late to matter";
  server.Start();
  ASSERT_TRUE(WaitServing(port));
  sender.join();
  ASSERT_TRUE(stream.Close().ok());
  const client::IngestTotals totals = stream.totals();
  EXPECT_GE(totals.reconnects, 1);
  EXPECT_EQ(totals.rejected, 0);
  EXPECT_GE(totals.accepted + totals.duplicates, static_cast<int64_t>(samples.size()));

  const int wait_status = server.Kill(SIGTERM);
  EXPECT_TRUE(WIFEXITED(wait_status) && WEXITSTATUS(wait_status) == 0) << "graceful exit";

  storage::StoreOptions store_options;
  store_options.path = db;
  auto store = storage::Store::Open(store_options);
  ASSERT_TRUE(store.ok()) << store.status();
  auto stored = (*store)->samples().ReadSamples({});
  ASSERT_TRUE(stored.ok()) << stored.status();
  std::set<uint64_t> seqs;
  for (const RangingSample& s : *stored) seqs.insert(*s.seq);
  EXPECT_EQ(stored->size(), samples.size()) << "no loss, no duplicates";
  EXPECT_EQ(seqs.size(), samples.size());
  EXPECT_EQ(*seqs.begin(), *samples.front().seq);
  EXPECT_EQ(*seqs.rbegin(), *samples.back().seq);
}

TEST(RestartTest, SecondServerOnTheSameDatabaseExitsNamingTheFileAndTheOwner) {
  test::TempDir dir("second-server");
  const std::string db = (dir.path() / "uwb.db").string();
  const int port = test::FreeLoopbackPort();
  ChildServer first(port, db);
  ASSERT_TRUE(WaitServing(port));

  const std::string log = (dir.path() / "second.log").string();
  const pid_t second = StartServerProcess(test::FreeLoopbackPort(), db, log);
  // Hang guard only (a second server that starts would never exit): not a timing assertion.
  int status = 0;
  pid_t done = 0;
  for (int k = 0; k < 600 && done == 0; ++k) {
    done = waitpid(second, &status, WNOHANG);
    if (done == 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (done == 0) {
    kill(second, SIGKILL);
    waitpid(second, &status, 0);
    FAIL() << "a second uwb-server started on a database already in use";
  }
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) != 0) << "wait status " << status;
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find(db), std::string::npos) << text;
  EXPECT_NE(text.find(absl::StrCat("process ", first.pid())), std::string::npos) << text;
  EXPECT_NE(text.find("already in use"), std::string::npos) << text;
  EXPECT_TRUE(WaitServing(port)) << "the first server is unaffected";
}

}  // namespace
}  // namespace uwb
