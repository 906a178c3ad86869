#include "server/rpc/positioning_service.h"

#include <limits>
#include <set>

#include "server/rpc/paging.h"
#include "server/util/log.h"
#include "server/wire/position_convert.h"
#include "server/wire/status.h"

namespace uwb::rpc {
grpc::Status PositioningService::GetLatest(grpc::ServerContext* context,
                                           const v1::GetLatestRequest* request,
                                           v1::TagPosition* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<PositionFix> fix = store_.positions().Latest(request->tag_id());
  if (!fix.ok()) return wire::ToGrpcStatus(fix.status());
  wire::PositionToProto(*fix, response);
  return grpc::Status::OK;
}

grpc::Status PositioningService::ListLatest(grpc::ServerContext* context,
                                            const v1::ListLatestRequest* request,
                                            v1::ListLatestResponse* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  absl::StatusOr<std::vector<PositionFix>> fixes = store_.positions().LatestAll();
  if (!fixes.ok()) return wire::ToGrpcStatus(fixes.status());
  absl::StatusOr<std::vector<PositionFix>> page = PageById(
      *std::move(fixes), [](const PositionFix& f) -> const std::string& { return f.tag; },
      PageKind::kLatest, request->page_token(), request->limit(), kMaxLatestPage,
      response->mutable_next_page_token());
  if (!page.ok()) return wire::ToGrpcStatus(page.status());
  for (const PositionFix& f : *page) wire::PositionToProto(f, response->add_positions());
  const live::TrackerStats s = tracker_.stats();
  v1::PositioningStats* out = response->mutable_stats();
  out->set_samples_offered(s.samples_offered);
  out->set_samples_dropped(s.samples_dropped);
  out->set_samples_late(s.samples_late);
  out->set_fixes(s.fixes);
  out->set_fixes_stored(s.fixes_stored);
  out->set_fixes_not_stored(s.fixes_not_stored);
  out->set_watcher_fixes_skipped(s.watcher_fixes_skipped);
  out->set_epochs_skipped(s.epochs_skipped);
  out->set_fixes_flagged(s.fixes_flagged);
  out->set_tags(s.tags);
  return grpc::Status::OK;
}

grpc::Status PositioningService::WatchPositions(grpc::ServerContext* context,
                                                const v1::WatchPositionsRequest* request,
                                                grpc::ServerWriter<v1::TagPosition>* writer) {
  absl::StatusOr<edge::Principal> who = auth_.Authorize(*context);
  if (!who.ok()) return wire::ToGrpcStatus(who.status());
  // The cursor is placed before the slot is taken, so a watch counted as open already sees
  // every later fix (tests wait on the count).
  uint64_t cursor = std::numeric_limits<uint64_t>::max();  // only fixes from now on
  tracker_.WaitForFixes(&cursor, std::chrono::milliseconds(0));
  absl::StatusOr<edge::StreamLimits::Slot> slot = limits_.Acquire(
      who->role, edge::StreamClient(*who, auth_.enabled(), context->peer()), "this position watch");
  if (!slot.ok()) return wire::ToGrpcStatus(slot.status());
  const std::set<std::string> tags(request->tag_ids().begin(), request->tag_ids().end());
  Log(LogLevel::kDebug, "positions.watch_started", {{"by", who->name}});
  while (!context->IsCancelled()) {
    if (tracker_.stopped()) return grpc::Status::OK;  // server shutting down
    for (const PositionFix& f : tracker_.WaitForFixes(&cursor, std::chrono::milliseconds(200))) {
      if (!tags.empty() && !tags.count(f.tag)) continue;
      v1::TagPosition p;
      wire::PositionToProto(f, &p);
      if (!writer->Write(p)) return grpc::Status::OK;
    }
  }
  return grpc::Status(grpc::StatusCode::CANCELLED, "the watcher went away");
}

grpc::Status PositioningService::GetTrack(grpc::ServerContext* context,
                                          const v1::GetTrackRequest* request,
                                          v1::GetTrackResponse* response) {
  if (auto who = auth_.Authorize(*context); !who.ok()) return wire::ToGrpcStatus(who.status());
  const int64_t from =
      request->from_ns() != 0 ? request->from_ns() : std::numeric_limits<int64_t>::min();
  const int64_t to = request->to_ns() != 0 ? request->to_ns() : std::numeric_limits<int64_t>::max();
  absl::StatusOr<int64_t> limit = PageLimit(request->limit(), kMaxTrackPage);
  if (!limit.ok()) return wire::ToGrpcStatus(limit.status());
  absl::StatusOr<std::optional<storage::TrackCursor>> after =
      ParseTrackPageToken(request->page_token());
  if (!after.ok()) return wire::ToGrpcStatus(after.status());
  absl::StatusOr<storage::TrackPage> page =
      store_.positions().ReadTrackPage(request->tag_id(), from, to, *limit, *after);
  if (!page.ok()) return wire::ToGrpcStatus(page.status());
  for (const PositionFix& f : page->fixes) wire::PositionToProto(f, response->add_positions());
  if (page->next) response->set_next_page_token(TrackPageToken(*page->next));
  return grpc::Status::OK;
}

}  // namespace uwb::rpc
