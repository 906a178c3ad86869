// uwb-sim's live gateway mode: plays simulated samples to a uwb-server through the gateway
// client at a fixed rate, stamping each with the wall-clock time it is sent (as a real gateway
// stamps its receive time) and numbering them from the wall clock. Blocking; not thread-safe.
#pragma once

#include <vector>

#include "absl/status/status.h"
#include "client/gateway_stream.h"
#include "server/core/ranging_sample.h"

namespace uwb::sim {

struct LiveGatewayReport {
  client::IngestTotals totals;
  double seconds = 0;
};

// `samples_per_second` 0 sends as fast as the server acknowledges.
absl::Status StreamLive(const std::vector<RangingSample>& samples,
                        const client::Connection& connection, client::GatewayOptions options,
                        double samples_per_second, LiveGatewayReport& report);

}  // namespace uwb::sim
