// uwbctl ingest FILE.csv: streams a CSV sample log to the server through the gateway client
// (at-least-once delivery, server-side dedupe), then prints what was stored.
#include <fstream>
#include <iostream>
#include <map>
#include <memory>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/gateway_stream.h"
#include "client/sample_log.h"
#include "client/uwbctl/command.h"
#include "server/core/status_macros.h"

namespace uwb::uwbctl {
namespace {

constexpr int kShownProblems = 20;

absl::Status Ingest(const Context& c) {
  if (c.words.size() != 1) {
    return absl::InvalidArgumentError("expected one FILE.csv (a sample log, see the README)");
  }
  const std::string& path = c.words[0];
  UWB_ASSIGN_OR_RETURN(int64_t batch_size, c.flags->Int("batch-size", 1, 10000));
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open '", path, "'"));
  absl::StatusOr<SampleLogReader> reader = SampleLogReader::Create(in);
  if (!reader.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", reader.status().message()));
  }

  // A log without a seq column is numbered by line: ingesting the same file again is then
  // recognised sample by sample (a resend), and the server's index stays append-only. Another
  // such file under the same gateway name reuses the numbers: stored, and warned about.
  const bool number_by_line = !reader->HasColumn("seq");
  // One stream per gateway: --gateway for all samples, else each line's gateway column.
  const std::string forced = c.flags->String("gateway");
  std::map<std::string, std::unique_ptr<client::GatewayStream>> streams;
  std::vector<std::string> unreadable;
  int64_t unreadable_count = 0, read = 0;
  while (true) {
    absl::StatusOr<std::optional<RangingSample>> next = reader->Next();
    if (!next.ok()) {
      if (unreadable.size() < kShownProblems) unreadable.emplace_back(next.status().message());
      ++unreadable_count;
      continue;
    }
    if (!next->has_value()) break;
    RangingSample& sample = **next;
    if (number_by_line) sample.seq = static_cast<uint64_t>(reader->line_number());
    std::string gateway = !forced.empty()           ? forced
                          : !sample.gateway.empty() ? sample.gateway
                                                    : "uwbctl";
    auto& stream = streams[gateway];
    if (!stream) {
      client::GatewayOptions options;
      options.gateway_id = gateway;
      options.batch_size = static_cast<int>(batch_size);
      options.max_reconnects = 10;
      options.on_retry = [gateway](const client::RetryEvent& e) {
        std::cerr << "uwbctl ingest: " << client::DescribeRetry(gateway, e) << "\n";
      };
      stream = std::make_unique<client::GatewayStream>(c.connection, options);
    }
    if (absl::Status s = stream->Add(sample, reader->line_number()); !s.ok()) {
      return ServerError(s);
    }
    ++read;
  }
  client::IngestTotals all;
  for (auto& [gateway, stream] : streams) {
    if (absl::Status s = stream->Close(); !s.ok()) return ServerError(s);
    const client::IngestTotals t = stream->totals();
    all.samples_acked += t.samples_acked;
    all.accepted += t.accepted;
    all.duplicates += t.duplicates;
    all.rejected += t.rejected;
    all.reused_seq += t.reused_seq;
    all.reconnects += t.reconnects;
    all.rejections.insert(all.rejections.end(), t.rejections.begin(), t.rejections.end());
  }
  if (c.json) {
    std::cout << absl::StrFormat(
        "{\"file\":%s,\"samples_read\":%d,\"unreadable_lines\":%d,\"accepted\":%d,"
        "\"duplicates\":%d,\"rejected\":%d,\"reused_seq\":%d,\"gateways\":%d,"
        "\"reconnects\":%d}\n",
        JsonQuote(path), read, unreadable_count, all.accepted, all.duplicates, all.rejected,
        all.reused_seq, streams.size(), all.reconnects);
  } else {
    std::cout << absl::StrFormat(
        "%s: %d samples read, %d accepted (newly stored), %d duplicates (already stored), %d "
        "rejected, %d unreadable lines\n",
        path, read, all.accepted, all.duplicates, all.rejected, unreadable_count);
  }
  // Warnings and problems on stderr: text, or with --json one JSON object per line.
  if (all.reused_seq > 0) {
    const std::string warning = absl::StrFormat(
        "%d stored samples reuse seqs that their gateway already used for other exchanges (a "
        "restarted gateway, or two logs under one gateway name); they are stored as new samples",
        all.reused_seq);
    std::cerr << (c.json ? absl::StrCat("{\"warning\":", JsonQuote(warning), "}")
                         : absl::StrCat("warning: ", warning))
              << "\n";
  }
  for (const std::string& problem : unreadable) {
    std::cerr << (c.json ? absl::StrCat("{\"unreadable\":", JsonQuote(problem), "}")
                         : absl::StrCat("unreadable: ", problem))
              << "\n";
  }
  for (size_t k = 0; k < all.rejections.size() && k < kShownProblems; ++k) {
    const client::Rejection& r = all.rejections[k];
    if (c.json) {
      std::cerr << absl::StrFormat("{\"rejected\":{\"line\":%d,\"field\":%s,\"reason\":%s}}\n",
                                   r.tag, JsonQuote(r.field), JsonQuote(r.reason));
    } else {
      std::cerr << absl::StrFormat("rejected: line %d: %s: %s\n", r.tag, r.field, r.reason);
    }
  }
  if (all.rejected > 0 || unreadable_count > 0) {
    return PartialError(absl::StrFormat(
        "%d samples rejected by the server and %d unreadable lines (listed above); the rest "
        "are stored",
        all.rejected, unreadable_count));
  }
  return absl::OkStatus();
}

}  // namespace

std::vector<Command> IngestCommands() {
  return {{"ingest",
           "FILE.csv [--gateway NAME]",
           "stream a CSV sample log to the server and print the counts (exit 3 when lines were "
           "rejected or unreadable)",
           {{"gateway", "", "send every sample as this gateway (default: the gateway column)"},
            {"batch-size", "500", "samples per batch"}},
           Ingest}};
}

}  // namespace uwb::uwbctl
