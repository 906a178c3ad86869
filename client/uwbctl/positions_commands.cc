// uwbctl positions [list|watch|track]: live tag positions for people and scripts.
#include <algorithm>
#include <iostream>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/cli_time.h"
#include "client/uwbctl/command.h"
#include "client/uwbctl/pages.h"
#include "server/core/status_macros.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb::uwbctl {
namespace {

constexpr char kHeader[] = "%-12s %-24s %9s %9s %9s %7s %10s %6s %7s %7s %-12s %-12s %6s\n";
constexpr char kRow[] =
    "%-12s %-24s %9.3f %9.3f %9.3f %7d %10.3f %6.2f %7.3f %7.3f %-12s %-12s %6d\n";

std::string QualityName(v1::FixQuality q) {
  return client::CliEnumWord(*v1::FixQuality_descriptor()->FindValueByNumber(q));
}

void PrintHeader() {
  std::cout << absl::StrFormat(kHeader, "TAG", "TIME (UTC)", "X (m)", "Y (m)", "Z (m)", "ANCHORS",
                               "RESID (m)", "DOP", "SIG_H", "SIG_V", "QUALITY", "EXCLUDED",
                               "CALIB");
}

void PrintRow(const v1::TagPosition& p) {
  std::cout << absl::StrFormat(
      kRow, p.tag_id(), client::FormatTimeNs(p.time_ns()), p.position().x_m(), p.position().y_m(),
      p.position().z_m(), p.anchors_used(), p.residual_rms_m(), p.dop(), p.horizontal_sigma_m(),
      p.vertical_sigma_m(), QualityName(p.quality()),
      p.excluded_anchor_ids().empty() ? std::string("-")
                                      : absl::StrJoin(p.excluded_anchor_ids(), ","),
      p.calibration_job_id());
  for (const std::string& r : p.quality_reasons()) std::cout << "    " << r << "\n";
}

// A list of fixes (ListLatestResponse or GetTrackResponse): JSON, or one table row each.
template <typename Response>
absl::Status PrintPositions(const Context& c, const Response& response) {
  if (c.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  PrintHeader();
  for (const v1::TagPosition& p : response.positions()) PrintRow(p);
  return absl::OkStatus();
}

absl::Status Latest(const Context& c) {
  auto stub = MakeStub<v1::Positioning>(c);
  if (!stub.ok()) return stub.status();
  v1::ListLatestResponse response;
  if (!c.flags->String("tag").empty()) {
    grpc::ClientContext context;
    client::AttachToken(c.connection, context);
    v1::GetLatestRequest request;
    request.set_tag_id(c.flags->String("tag"));
    auto s = (*stub)->GetLatest(&context, request, response.add_positions());
    if (!s.ok()) return ServerError(s);
  } else if (auto s = ReadPages(
                 v1::ListLatestRequest(),
                 [&](const v1::ListLatestRequest& r, v1::ListLatestResponse* page) {
                   grpc::ClientContext context;
                   client::AttachToken(c.connection, context);
                   return ServerError((*stub)->ListLatest(&context, r, page));
                 },
                 [](v1::ListLatestResponse& r) { return r.mutable_positions(); }, &response);
             !s.ok()) {
    return s;
  }
  std::sort(response.mutable_positions()->begin(), response.mutable_positions()->end(),
            [](const auto& a, const auto& b) { return NaturalLess(a.tag_id(), b.tag_id()); });
  return PrintPositions(c, response);
}

absl::Status Watch(const Context& c) {
  UWB_ASSIGN_OR_RETURN(int64_t count, c.flags->Int("count", 0, INT64_MAX));
  auto stub = MakeStub<v1::Positioning>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  v1::WatchPositionsRequest request;
  for (const std::string& t :
       std::vector<std::string>(absl::StrSplit(c.flags->String("tags"), ',', absl::SkipEmpty()))) {
    request.add_tag_ids(t);
  }
  auto reader = (*stub)->WatchPositions(&context, request);
  if (!c.json) PrintHeader();
  int64_t seen = 0;
  for (v1::TagPosition p; reader->Read(&p);) {
    if (c.json) {
      PrintJson(p);
    } else {
      PrintRow(p);
    }
    std::cout.flush();
    if (count > 0 && ++seen >= count) {
      context.TryCancel();
      break;
    }
  }
  const grpc::Status s = reader->Finish();
  if (count > 0 && seen >= count) return absl::OkStatus();
  if (!s.ok()) return ServerError(s);
  // The server ends watches only when it stops: a watcher must not mistake that for success.
  return ServerError(absl::UnavailableError(
      absl::StrCat("the server ended the stream after ", seen,
                   " fixes (it is shutting down or restarting); watch again when it is back")));
}

absl::Status Track(const Context& c) {
  if (c.words.size() != 1) return absl::InvalidArgumentError("expected one TAG id");
  absl::StatusOr<int64_t> from = WindowStart(c);
  absl::StatusOr<int64_t> to = client::ParseTimeNs("--to", c.flags->String("to"));
  absl::StatusOr<int64_t> limit = c.flags->Int("limit", 0, INT64_MAX);
  for (const absl::Status& s : {from.status(), to.status(), limit.status()}) {
    if (!s.ok()) return s;
  }
  auto stub = MakeStub<v1::Positioning>(c);
  if (!stub.ok()) return stub.status();
  v1::GetTrackRequest request;
  request.set_tag_id(c.words[0]);
  request.set_from_ns(*from);
  request.set_to_ns(*to);
  // Page after page (the server answers at most one page a call) until the window or --limit
  // is exhausted; JSON is one response holding them all, as before paging.
  v1::GetTrackResponse response;
  do {
    const int64_t want = *limit > 0 ? *limit - response.positions_size() : 0;
    request.set_limit(want);
    grpc::ClientContext context;
    client::AttachToken(c.connection, context);
    v1::GetTrackResponse page;
    if (auto s = (*stub)->GetTrack(&context, request, &page); !s.ok()) return ServerError(s);
    for (v1::TagPosition& p : *page.mutable_positions()) {
      *response.add_positions() = std::move(p);
    }
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty() && (*limit == 0 || response.positions_size() < *limit));
  if (response.positions().empty()) {
    // An empty window of a known tag is an answer; a tag never positioned is a typo to report,
    // as `positions --tag` does.
    grpc::ClientContext latest_context;
    client::AttachToken(c.connection, latest_context);
    v1::GetLatestRequest latest;
    latest.set_tag_id(c.words[0]);
    v1::TagPosition ignored;
    if (auto s = (*stub)->GetLatest(&latest_context, latest, &ignored); !s.ok()) {
      return ServerError(s);
    }
  }
  return PrintPositions(c, response);
}

}  // namespace

std::vector<Command> PositionCommands() {
  return {
      {"positions",
       "[--tag T]",
       "the latest fix of every tag (or one)",
       {{"tag", "", "only this tag"}},
       Latest},
      {"positions watch",
       "[--tags A,B] [--count N]",
       "stream new fixes as they are solved (--json: one object per line)",
       {{"tags", "", "comma-separated tags (default: all)"},
        {"count", "0", "stop after N fixes (0: until interrupted)"}},
       Watch},
      {"positions track",
       "TAG [--from T|--since D] [--to T] [--limit N]",
       "a tag's position history (NOT_FOUND for a tag never positioned)",
       {{"from", "0", "from this time: Unix ns or RFC 3339 (2026-12-13T08:00Z)"},
        {"since", "", "the last duration (10m, 2h): --from now minus it"},
        {"to", "0", "until this time, Unix ns or RFC 3339 (0: now)"},
        {"limit", "0", "at most N fixes (0: all)"}},
       Track},
  };
}

}  // namespace uwb::uwbctl
