// `uwbctl zones ...` against a real uwb-server child (loopback, temporary database, tokens): an
// operator defines a zone, bad polygons and a viewer's attempt are refused with the exit codes
// and messages a script can rely on, a viewer's `zones events --watch` sees exactly ENTER then
// EXIT while `uwbctl ingest` streams a tag walking through, and the stored events and the zone
// list agree.
#include <fstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/cli/cli_process.h"
#include "tests/zones/site_walk.h"

namespace uwb::test {
namespace {

using std::chrono::seconds;
using ::testing::HasSubstr;

constexpr char kOperator[] = "operator-token-zones-0123456789";
constexpr char kViewer[] = "viewer-token-zones-0123456789";
constexpr int64_t kStart = 1'700'000'000'000'000'000;

size_t Count(const std::string& text, const std::string& part) {
  size_t n = 0;
  for (size_t at = text.find(part); at != std::string::npos; at = text.find(part, at + 1)) ++n;
  return n;
}

class ZonesCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string tokens = dir_.File("tokens.txt");
    std::ofstream(tokens) << "operator " << kOperator << " op\nviewer " << kViewer << " dash\n";
    std::filesystem::permissions(
        tokens, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
    server_ = std::make_unique<ServerChild>(
        std::vector<std::string>{"--auth-tokens", tokens, "--db", dir_.File("db/uwb.db"),
                                 "--log-level", "debug"},
        dir_, "server");
  }

  RunResult Uwbctl(const std::string& token, std::vector<std::string> args) {
    args.insert(args.begin(), {"--server", server_->address(), "--token", token});
    return RunBinary(UWBCTL_BINARY, args, seconds(60), dir_);
  }

  // The room's fleet and a tag's walk from x 2 to 18 at y 5, as the files uwbctl reads.
  void WriteFiles() {
    std::ofstream fleet(dir_.File("fleet.csv"));
    fleet << "id,role,x_m,y_m,z_m\n";
    for (const zones::test::SiteAnchor& a : zones::test::RoomAnchors()) {
      fleet << a.id << ",anchor," << a.x_m << "," << a.y_m << ",0\n";
    }
    fleet << "T0,tag,,,\n";
    std::ofstream walk(dir_.File("walk.csv"));
    walk << "initiator,responder,poll_tx,poll_rx,resp_tx,resp_rx,final_tx,final_rx,time_ns\n";
    uint64_t n = 0;
    for (const RangingSample& s : zones::test::Walk("T0", 2, 18, 5, kStart, &n)) {
      const DsTwrTimestamps& t = s.timestamps;
      walk << s.initiator << "," << s.responder << "," << t.poll_tx << "," << t.poll_rx << ","
           << t.resp_tx << "," << t.resp_rx << "," << t.final_tx << "," << t.final_rx << ","
           << *s.time_ns << "\n";
    }
  }

  TempFolder dir_;
  std::unique_ptr<ServerChild> server_;
};

TEST_F(ZonesCliTest, AddRefuseWatchListAndRemove) {
  ASSERT_GT(server_->port(), 0) << server_->Log();
  WriteFiles();
  RunResult r = Uwbctl(kOperator, {"devices", "import", dir_.File("fleet.csv")});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;

  r = Uwbctl(kOperator, {"zones", "add", "dock", "--polygon", "8,3;12,3;12,7;8,7"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("dock"));
  EXPECT_THAT(r.out, HasSubstr("8,3;12,3;12,7;8,7"));

  // Refusals: the server's reason for a bad polygon (exit 2, INVALID_ARGUMENT), uwbctl's own
  // for text that is no polygon (exit 2), and a viewer may not define zones (exit 1).
  r = Uwbctl(kOperator, {"zones", "add", "bow", "--polygon", "0,0;10,10;10,0;0,10"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("uwbctl zones add: zone 'bow': polygon edge 0 (vertex 0 -> 1) and "
                               "edge 2 (vertex 2 -> 3) cross or overlap"));
  r = Uwbctl(kOperator, {"zones", "add", "x", "--polygon", "1,2;3"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("--polygon: vertex 1 '3' is not accepted; expected X,Y in metres"));
  r = Uwbctl(kOperator, {"zones", "add", "band", "--polygon", "0,0;1,0;1,1", "--z-min", "2"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("only z_min_m is set"));
  r = Uwbctl(kViewer, {"zones", "add", "v", "--polygon", "0,0;1,0;1,1"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("role 'viewer' may not call this; it needs operator"));

  // A viewer watches (the server logs when the watch is registered) while the walk streams in.
  RunResult watched;
  std::thread watcher([&] {
    watched = Uwbctl(kViewer, {"zones", "events", "--watch", "--count", "2", "--json"});
  });
  EXPECT_TRUE(server_->WaitForLog("event=zones.watch_started")) << server_->Log();
  r = Uwbctl(kOperator, {"ingest", dir_.File("walk.csv"), "--gateway", "gw-1"});
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  watcher.join();
  ASSERT_EQ(watched.exit_code, 0) << watched.out << watched.err << server_->Log();
  // NDJSON, enums in the CLI's words (README "Scripting uwbctl").
  EXPECT_EQ(Count(watched.out, "\"kind\":\"enter\""), 1u) << watched.out;
  EXPECT_EQ(Count(watched.out, "\"kind\":\"exit\""), 1u) << watched.out;
  EXPECT_LT(watched.out.find("\"enter\""), watched.out.find("\"exit\""));
  EXPECT_EQ(Count(watched.out, "\"zone_id\":\"dock\""), 2u) << watched.out;
  EXPECT_EQ(Count(watched.out, "\n"), 2u) << "one object per line:\n" << watched.out;

  // The stored events, as a table: enter, then exit, then nothing.
  r = Uwbctl(kViewer, {"zones", "events", "--tag", "T0"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const size_t enter = r.out.find(" enter ");
  const size_t exit = r.out.find(" exit ");
  ASSERT_NE(enter, std::string::npos) << r.out;
  ASSERT_NE(exit, std::string::npos) << r.out;
  EXPECT_LT(enter, exit);
  EXPECT_EQ(Count(r.out, "\n"), 3u) << "a header and two events:\n" << r.out;
  r = Uwbctl(kViewer, {"zones", "events", "--from", "5", "--to", "4"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.err, HasSubstr("expected from_ns < to_ns"));

  r = Uwbctl(kViewer, {"zones", "list", "--json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"id\":\"dock\""));
  EXPECT_THAT(r.out, HasSubstr("\"occupant_tag_ids\":[]")) << "the tag has left";

  r = Uwbctl(kOperator, {"zones", "rm", "dock"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, "deleted zone dock\n");
  r = Uwbctl(kOperator, {"zones", "rm", "dock"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("uwbctl zones rm: zone 'dock' does not exist"));
  EXPECT_TRUE(server_->running()) << server_->Log();
}

}  // namespace
}  // namespace uwb::test
