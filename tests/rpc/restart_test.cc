// The server process is SIGKILLed in the middle of a gateway stream and restarted on the same
// address and database: after the client's resends, every sample is stored exactly once. And a
// second server process on a database already in use is refused.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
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

// Whether a server answers a health check on `port` within 60 s (a bound against a hang only: a
// start under a sanitizer on a loaded machine can take a while). Each check waits for the
// listener instead of failing fast; one that fails anyway is tried again on a new channel (on a
// loaded machine, a connection made while the restarted process is still starting was seen to
// break: "Broken pipe", "Connection reset by peer", the process fine and serving just after).
bool WaitServing(int port) {
  const auto until = std::chrono::system_clock::now() + std::chrono::seconds(60);
  grpc::Status status;
  do {
    client::Connection c;
    c.server = absl::StrCat("127.0.0.1:", port);
    auto stub = grpc::health::v1::Health::NewStub(*client::MakeChannel(c));
    grpc::ClientContext context;
    context.set_wait_for_ready(true);
    context.set_deadline(until);
    grpc::health::v1::HealthCheckResponse response;
    status = stub->Check(&context, {}, &response);
    if (status.ok()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  } while (std::chrono::system_clock::now() < until);
  ADD_FAILURE() << "no health answer on port " << port << ": " << status.error_message();
  return false;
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

  // The second half of the samples is added only once the server is killed, so the kill always
  // comes in the middle of the stream, however fast the first half goes through: the gateway
  // has to reconnect and resend to a new process. (The first half is paced, so batches are
  // usually in flight at the kill too; nothing below depends on it.)
  const size_t half = samples.size() / 2;
  std::atomic<bool> killed{false};
  std::thread sender([&] {
    for (size_t k = 0; k < samples.size(); ++k) {
      if (k == half) {
        for (int w = 0; w < 12000 && !killed; ++w) {  // 60 s against a hang
          std::this_thread::sleep_for(std::chrono::milliseconds(5));
        }
      }
      const absl::Status added = stream.Add(samples[k]);
      EXPECT_TRUE(added.ok()) << added;
      if (!added.ok()) return;
      if (k < half && k % 200 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(3));
    }
  });
  struct JoinOnExit {
    std::thread& thread;
    std::atomic<bool>& killed;
    ~JoinOnExit() {
      killed = true;
      if (thread.joinable()) thread.join();
    }
  } join_sender{sender, killed};
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (stream.totals().batches_acked < 20 && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_GE(stream.totals().batches_acked, 20) << "the server never acknowledged 20 batches";
  server.Kill(SIGKILL);
  killed = true;
  const int64_t acked_at_kill = stream.totals().samples_acked;
  EXPECT_LE(acked_at_kill, static_cast<int64_t>(half)) << "the second half came before the kill";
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
  for (int k = 0; k < 1200 && done == 0; ++k) {  // 60 s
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
