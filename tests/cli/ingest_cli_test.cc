// `uwbctl ingest` against a real uwb-server child (loopback, temporary database), on logs made by
// the real uwb-sim: two logs under one gateway name reuse seqs, and the second is stored (with a
// warning) rather than called duplicates; a resend is all duplicates; a full database makes
// uwbctl give up after visible retries instead of hanging.
#include <algorithm>
#include <cctype>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/cli/cli_process.h"

namespace uwb::test {
namespace {

using std::chrono::seconds;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr seconds kSimTimeout{120};
constexpr seconds kIngestTimeout{120};

// The `seq` column of a sample log (the sample count is its size).
std::vector<uint64_t> Seqs(const std::string& csv_path) {
  std::istringstream in(ReadFile(csv_path));
  std::string line;
  std::getline(in, line);
  std::vector<std::string> header;
  for (std::stringstream h(line); std::getline(h, line, ',');) header.push_back(line);
  const auto column = std::find(header.begin(), header.end(), "seq") - header.begin();
  std::vector<uint64_t> seqs;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::stringstream fields(line);
    std::string field;
    for (long k = 0; k <= column; ++k) std::getline(fields, field, ',');
    seqs.push_back(std::stoull(field));
  }
  return seqs;
}

struct Counts {
  int64_t read = -1, stored = -1, duplicates = -1, rejected = -1;
};

// "FILE: N samples read, N accepted (newly stored), N duplicates (already stored), N rejected"
std::optional<Counts> ParseSummary(const std::string& out) {
  const std::regex summary(
      R"(([0-9]+) samples read, ([0-9]+) accepted \(newly stored\), ([0-9]+) duplicates )"
      R"(\(already stored\), )"
      R"(([0-9]+) rejected)");
  std::smatch m;
  if (!std::regex_search(out, m, summary)) return std::nullopt;
  return Counts{std::stoll(m[1]), std::stoll(m[2]), std::stoll(m[3]), std::stoll(m[4])};
}

// A flat JSON object of strings and integers, strictly: nullopt for anything else.
std::optional<std::map<std::string, std::string>> ParseFlatJson(const std::string& text) {
  std::map<std::string, std::string> fields;
  size_t k = 0;
  const auto skip = [&] {
    while (k < text.size() && std::isspace(static_cast<unsigned char>(text[k]))) ++k;
  };
  const auto string = [&]() -> std::optional<std::string> {
    if (k >= text.size() || text[k] != '"') return std::nullopt;
    std::string s;
    for (++k; k < text.size() && text[k] != '"'; ++k) {
      if (text[k] == '\\') {
        if (++k >= text.size()) return std::nullopt;
      }
      s += text[k];
    }
    if (k >= text.size()) return std::nullopt;
    ++k;
    return s;
  };
  skip();
  if (k >= text.size() || text[k++] != '{') return std::nullopt;
  for (;;) {
    skip();
    std::optional<std::string> key = string();
    if (!key) return std::nullopt;
    skip();
    if (k >= text.size() || text[k++] != ':') return std::nullopt;
    skip();
    std::string value;
    if (k < text.size() && text[k] == '"') {
      std::optional<std::string> s = string();
      if (!s) return std::nullopt;
      value = *s;
    } else {
      while (k < text.size() &&
             (std::isdigit(static_cast<unsigned char>(text[k])) || text[k] == '-')) {
        value += text[k++];
      }
      if (value.empty()) return std::nullopt;
    }
    if (!fields.emplace(*key, value).second) return std::nullopt;
    skip();
    if (k < text.size() && text[k] == ',') {
      ++k;
      continue;
    }
    if (k < text.size() && text[k] == '}') break;
    return std::nullopt;
  }
  ++k;
  skip();
  if (k != text.size()) return std::nullopt;
  return fields;
}

class IngestCliTest : public ::testing::Test {
 protected:
  // uwb-sim site ... --out `name`; returns its path.
  std::string Simulate(const std::string& name, std::vector<std::string> args) {
    const std::string path = dir_.File(name);
    args.insert(args.begin(), "site");
    args.insert(args.end(), {"--out", path});
    const RunResult r = RunBinary(UWB_SIM_BINARY, args, kSimTimeout, dir_);
    EXPECT_FALSE(r.timed_out);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return path;
  }

  // The issue's two logs: a site with anchor pairs and a tag, then (another seed) the tag
  // phase alone; both under the default gateway name, both numbered from seq 1.
  void MakeIssueLogs() {
    a_ = Simulate("a.csv", {"--anchors", "6", "--tags", "1", "--duration", "5"});
    b_ = Simulate("b.csv", {"--anchors", "6", "--tags", "1", "--duration", "5", "--anchor-samples",
                            "0", "--seed", "2"});
    a_seqs_ = Seqs(a_);
    b_seqs_ = Seqs(b_);
    const std::set<uint64_t> in_a(a_seqs_.begin(), a_seqs_.end());
    for (uint64_t seq : b_seqs_) reused_ += in_a.count(seq);
    // Preconditions of the reproduction: b is not empty and reuses a's seqs.
    ASSERT_GT(b_seqs_.size(), 0u);
    ASSERT_GT(reused_, 0);
  }

  RunResult Uwbctl(const ServerChild& server, std::vector<std::string> args) {
    args.insert(args.begin(), {"--server", server.address()});
    return RunBinary(UWBCTL_BINARY, args, kIngestTimeout, dir_);
  }

  TempFolder dir_;
  std::string a_, b_;
  std::vector<uint64_t> a_seqs_, b_seqs_;
  int64_t reused_ = 0;
};

TEST_F(IngestCliTest, SecondLogReusingSeqsIsStoredWithAWarningAndAResendIsDuplicates) {
  ASSERT_NO_FATAL_FAILURE(MakeIssueLogs());
  ServerChild server({"--insecure-no-auth", "--db", dir_.File("db/uwb.db")}, dir_, "server");
  ASSERT_GT(server.port(), 0) << server.Log();
  const int64_t na = static_cast<int64_t>(a_seqs_.size());
  const int64_t nb = static_cast<int64_t>(b_seqs_.size());

  const RunResult first = Uwbctl(server, {"ingest", a_});
  ASSERT_FALSE(first.timed_out);
  ASSERT_EQ(first.exit_code, 0) << first.out << first.err;
  std::optional<Counts> c = ParseSummary(first.out);
  ASSERT_TRUE(c.has_value()) << first.out;
  EXPECT_EQ(c->read, na);
  EXPECT_EQ(c->stored, na);
  EXPECT_EQ(c->duplicates, 0);
  EXPECT_THAT(first.err, Not(HasSubstr("warning")));

  // Before the fix this stored 0 and called all of b duplicates.
  const RunResult second = Uwbctl(server, {"ingest", b_});
  ASSERT_FALSE(second.timed_out);
  ASSERT_EQ(second.exit_code, 0) << second.out << second.err;
  c = ParseSummary(second.out);
  ASSERT_TRUE(c.has_value()) << second.out;
  EXPECT_EQ(c->read, nb);
  EXPECT_GT(c->stored, 0);
  EXPECT_EQ(c->stored, nb) << "every valid sample of b is a new exchange";
  EXPECT_EQ(c->duplicates, 0);
  EXPECT_EQ(c->rejected, 0) << second.err;
  EXPECT_THAT(second.err,
              HasSubstr("warning: " + std::to_string(reused_) + " stored samples reuse seqs"));

  const RunResult again = Uwbctl(server, {"ingest", a_});
  ASSERT_FALSE(again.timed_out);
  ASSERT_EQ(again.exit_code, 0) << again.out << again.err;
  c = ParseSummary(again.out);
  ASSERT_TRUE(c.has_value()) << again.out;
  EXPECT_EQ(c->read, na);
  EXPECT_EQ(c->stored, 0);
  EXPECT_EQ(c->duplicates, na);
  EXPECT_THAT(again.err, Not(HasSubstr("warning")));
  EXPECT_TRUE(server.running()) << server.Log();
}

TEST_F(IngestCliTest, JsonOutputParsesAndCountsReusedSeqs) {
  ASSERT_NO_FATAL_FAILURE(MakeIssueLogs());
  ServerChild server({"--insecure-no-auth", "--db", dir_.File("db/uwb.db")}, dir_, "server");
  ASSERT_GT(server.port(), 0) << server.Log();
  struct Step {
    std::string path;
    int64_t read, accepted, duplicates, reused_seq;
  };
  const int64_t na = static_cast<int64_t>(a_seqs_.size());
  const int64_t nb = static_cast<int64_t>(b_seqs_.size());
  const Step steps[] = {{a_, na, na, 0, 0}, {b_, nb, nb, 0, reused_}, {b_, nb, 0, nb, 0}};
  for (const Step& step : steps) {
    const RunResult r = Uwbctl(server, {"--json", "ingest", step.path});
    ASSERT_FALSE(r.timed_out);
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
    std::optional<std::map<std::string, std::string>> json = ParseFlatJson(r.out);
    ASSERT_TRUE(json.has_value()) << "not a JSON object: " << r.out;
    ASSERT_TRUE(json->count("reused_seq")) << r.out;
    EXPECT_EQ(json->at("file"), step.path);
    EXPECT_EQ(json->at("samples_read"), std::to_string(step.read)) << r.out;
    EXPECT_EQ(json->at("accepted"), std::to_string(step.accepted)) << r.out;
    EXPECT_EQ(json->at("duplicates"), std::to_string(step.duplicates)) << r.out;
    EXPECT_EQ(json->at("rejected"), "0") << r.out;
    EXPECT_EQ(json->at("reused_seq"), std::to_string(step.reused_seq)) << r.out;
  }
}

TEST_F(IngestCliTest, FullDatabaseFailsWithRetriesInsteadOfHanging) {
  // ~18 000 samples: several MiB as rows, far more than the 1 MiB the database may grow to.
  const std::string big =
      Simulate("big.csv", {"--anchors", "10", "--tags", "0", "--anchor-samples", "400"});
  ASSERT_GT(std::filesystem::file_size(big), 2u << 20);
  ServerChild server({"--insecure-no-auth", "--db", dir_.File("db/uwb.db"), "--max-db-mb", "1"},
                     dir_, "server");
  ASSERT_GT(server.port(), 0) << server.Log();

  // uwbctl retries 10 times with backoff capped at 5 s (~27 s) and then gives up.
  const RunResult r = Uwbctl(server, {"ingest", big});
  ASSERT_FALSE(r.timed_out) << "uwbctl ingest still ran after " << kIngestTimeout.count()
                            << " s; stderr:\n"
                            << r.err;
  EXPECT_NE(r.exit_code, 0) << r.out;
  EXPECT_EQ(r.exit_code, 1) << r.err;  // a failed call, not a usage error or a crash
  EXPECT_THAT(r.err, HasSubstr("retry"));
  EXPECT_THAT(r.err, HasSubstr("full"));
  EXPECT_GE(std::count(r.err.begin(), r.err.end(), '\n'), 2) << r.err;
  EXPECT_FALSE(ParseSummary(r.out).has_value()) << "counts printed as if it succeeded: " << r.out;
  EXPECT_TRUE(server.running()) << "the server must survive a full database:\n" << server.Log();
}

}  // namespace
}  // namespace uwb::test
