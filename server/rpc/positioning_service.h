// The Positioning gRPC service: latest fixes and tracks from the store's position history, and
// a watch stream fed by the live tracker. Reads need `operator` or `viewer`. Thread-safe.
#pragma once

#include "server/edge/auth.h"
#include "server/edge/stream_limits.h"
#include "server/live/position_tracker.h"
#include "storage/store.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb::rpc {

class PositioningService final : public v1::Positioning::Service {
 public:
  PositioningService(storage::Store& store, live::PositionTracker& tracker,
                     const edge::Authorizer& auth, edge::StreamLimits& limits)
      : store_(store), tracker_(tracker), auth_(auth), limits_(limits) {}

  grpc::Status GetLatest(grpc::ServerContext* context, const v1::GetLatestRequest* request,
                         v1::TagPosition* response) override;
  grpc::Status ListLatest(grpc::ServerContext* context, const v1::ListLatestRequest* request,
                          v1::ListLatestResponse* response) override;
  grpc::Status WatchPositions(grpc::ServerContext* context,
                              const v1::WatchPositionsRequest* request,
                              grpc::ServerWriter<v1::TagPosition>* writer) override;
  grpc::Status GetTrack(grpc::ServerContext* context, const v1::GetTrackRequest* request,
                        v1::GetTrackResponse* response) override;

 private:
  storage::Store& store_;
  live::PositionTracker& tracker_;
  const edge::Authorizer& auth_;
  edge::StreamLimits& limits_;  // every WatchPositions holds a slot (and a thread) while open
};

}  // namespace uwb::rpc
