// GET /metrics: the server's counters and gauges in the Prometheus text format, read at scrape
// time from where they are kept (the store, the tracker, ingest, stream limits, the push feed,
// the calibration jobs in the database, the database files). Thread-safe.
#pragma once

#include <functional>
#include <string>

#include "server/edge/ingest_counters.h"
#include "server/edge/stream_limits.h"
#include "server/http/feed.h"
#include "server/http/listener.h"
#include "server/live/position_tracker.h"
#include "storage/store.h"
#include "uwb/v1/mqtt.pb.h"

namespace uwb::http {

struct MetricsSources {
  storage::Store* store = nullptr;
  live::PositionTracker* tracker = nullptr;
  const edge::IngestCounters* ingest = nullptr;
  const edge::StreamLimits* limits = nullptr;
  const FeedHub* feed = nullptr;
  const zones::ZoneMonitor* zones = nullptr;  // optional
  // The MQTT publisher's counts; empty when MQTT is off.
  std::function<v1::MqttPublisherStats()> mqtt_stats;
  const ListenerStats* listener = nullptr;  // the HTTP listener's refusals; optional
};

// Upper bounds, seconds, of the calibration job duration histogram.
inline constexpr std::array<double, 9> kJobDurationBoundsS = {0.1, 0.5, 1,   5,   10,
                                                              30,  60,  300, 1800};

// The exposition text; `ready` is the readiness /readyz reports.
std::string RenderMetrics(const MetricsSources& sources, bool ready);

}  // namespace uwb::http
