#include "server/http/metrics.h"

#include <sys/stat.h>

#include <algorithm>
#include <map>

#include "server/edge/accept_guard.h"
#include "server/http/metrics_text.h"
#include "server/util/log.h"

namespace uwb::http {
namespace {

double FileBytes(const std::string& path) {
  struct stat st {};
  return stat(path.c_str(), &st) == 0 ? static_cast<double>(st.st_size) : 0;
}

void Single(MetricsText& m, const std::string& name, const char* type, const std::string& help,
            double value) {
  m.Family(name, type, help);
  m.Sample({}, value);
}

void IngestMetrics(MetricsText& m, const edge::IngestCounters& ingest) {
  const std::map<std::string, edge::GatewayIngestTotals> totals = ingest.Snapshot();
  struct Column {
    const char* name;
    const char* help;
    int64_t edge::GatewayIngestTotals::*field;
  };
  for (const Column& c : {
           Column{"uwb_ingest_samples_total", "Samples stored (new rows), by gateway",
                  &edge::GatewayIngestTotals::samples_accepted},
           Column{"uwb_ingest_duplicate_samples_total",
                  "Samples already stored (resends), by gateway",
                  &edge::GatewayIngestTotals::samples_duplicate},
           Column{"uwb_ingest_rejected_samples_total",
                  "Samples refused by the ingest policy, by gateway",
                  &edge::GatewayIngestTotals::samples_rejected},
           Column{"uwb_ingest_batches_total", "Batches acknowledged, by gateway",
                  &edge::GatewayIngestTotals::batches},
       }) {
    m.Family(c.name, "counter", c.help);
    for (const auto& [gateway, t] : totals) {
      m.Sample({{"gateway", gateway}}, static_cast<double>(t.*c.field));
    }
  }
}

void StoreMetrics(MetricsText& m, const storage::Store& store) {
  const storage::StoreStats s = store.stats();
  Single(m, "uwb_store_samples_inserted_total", "counter", "Sample rows committed since start",
         static_cast<double>(s.samples_inserted));
  Single(m, "uwb_store_samples_duplicate_total", "counter",
         "Samples found already stored at commit since start",
         static_cast<double>(s.samples_duplicate));
  Single(m, "uwb_store_batches_committed_total", "counter", "Batches committed since start",
         static_cast<double>(s.batches_committed));
  Single(m, "uwb_store_batches_failed_total", "counter", "Batches the database refused",
         static_cast<double>(s.batches_failed));
  Single(m, "uwb_store_transactions_total", "counter", "Write transactions committed",
         static_cast<double>(s.transactions));
  Single(m, "uwb_store_retention_deleted_total", "counter", "Samples deleted by retention",
         static_cast<double>(s.retention_deleted));
  Single(m, "uwb_store_failing_writes", "gauge",
         "Write transactions in a row the database refused (0: healthy)",
         static_cast<double>(s.failing_writes));
  Single(m, "uwb_store_queue_samples", "gauge", "Samples submitted, not yet committed",
         static_cast<double>(s.queue_samples));
  Single(m, "uwb_store_queue_batches", "gauge", "Batches submitted, not yet committed",
         static_cast<double>(s.queue_batches));
  m.Family("uwb_store_commit_latency_seconds", "histogram",
           "Time of a batch from submit to the commit that made it durable");
  m.Histogram({}, storage::kCommitLatencyBoundsS, s.commit_latency_counts, s.commit_latency_sum_s);
  const std::string& path = store.options().path;
  m.Family("uwb_database_bytes", "gauge", "Size of the SQLite database files");
  m.Sample({{"file", "db"}}, FileBytes(path));
  m.Sample({{"file", "wal"}}, FileBytes(path + "-wal"));
  Single(m, "uwb_sqlite_memory_bytes", "gauge",
         "Heap memory SQLite holds (page caches: the writer's grows to 64 MiB with the database)",
         static_cast<double>(s.sqlite_memory_bytes));
}

void TrackerMetrics(MetricsText& m, const live::PositionTracker& tracker) {
  const live::TrackerStats t = tracker.stats();
  Single(m, "uwb_tracker_samples_offered_total", "counter",
         "Committed samples handed to live positioning", static_cast<double>(t.samples_offered));
  Single(m, "uwb_tracker_samples_dropped_total", "counter",
         "Samples live positioning dropped (its queue was full; they are stored)",
         static_cast<double>(t.samples_dropped));
  Single(m, "uwb_tracker_fixes_total", "counter", "Position fixes published",
         static_cast<double>(t.fixes));
  Single(m, "uwb_tracker_fixes_flagged_total", "counter",
         "Fixes published with a quality other than good", static_cast<double>(t.fixes_flagged));
  Single(m, "uwb_tracker_epochs_skipped_total", "counter",
         "Ranging epochs without a fix (too few anchors, degenerate geometry)",
         static_cast<double>(t.epochs_skipped));
  Single(m, "uwb_tracker_anchors_excluded_total", "counter",
         "Ranges dropped from fixes as inconsistent (NLOS)",
         static_cast<double>(t.anchors_excluded));
  Single(m, "uwb_tracker_tags", "gauge", "Tags whose ranging state is held",
         static_cast<double>(t.tags));
  Single(m, "uwb_tracker_tags_evicted_total", "counter", "Tags forgotten (idle or over the cap)",
         static_cast<double>(t.tags_evicted));
}

void DescriptorMetrics(MetricsText& m) {
  const edge::AcceptGuardStats g = edge::AcceptGuard::stats();
  Single(m, "uwb_open_files_limit", "gauge", "The process's limit of open file descriptors",
         static_cast<double>(edge::OpenFilesLimit()));
  Single(m, "uwb_accept_exhausted_total", "counter",
         "gRPC accepts that found no file descriptor left", static_cast<double>(g.exhausted_total));
  Single(m, "uwb_connections_shed_total", "counter",
         "Connections closed at once for want of a file descriptor",
         static_cast<double>(g.shed_total));
  Single(m, "uwb_grpc_connections_over_share_total", "counter",
         "Of them: gRPC connections past gRPC's share of the descriptors (three eighths are kept "
         "for the HTTP listener and the rest of the server)",
         static_cast<double>(g.headroom_shed_total));
}

void FeedMetrics(MetricsText& m, const FeedHub& feed) {
  const FeedStats f = feed.stats();
  Single(m, "uwb_http_feed_clients", "gauge", "Push feed clients connected",
         static_cast<double>(f.clients));
  Single(m, "uwb_http_feed_subscriptions_total", "counter", "Push feed subscriptions opened",
         static_cast<double>(f.subscriptions_total));
  Single(m, "uwb_http_feed_refused_total", "counter",
         "Push feed subscriptions refused (client limit)", static_cast<double>(f.refused_total));
  Single(m, "uwb_http_feed_items_sent_total", "counter", "Items handed to push feed clients",
         static_cast<double>(f.items_sent));
  Single(m, "uwb_http_feed_items_skipped_total", "counter",
         "Items slow push feed clients lost (they fell off the shared history)",
         static_cast<double>(f.items_skipped));
  Single(m, "uwb_http_feed_reader_skipped_total", "counter",
         "Fixes and zone events the push feed's readers missed (they fell behind)",
         static_cast<double>(f.reader_skipped));
  Single(m, "uwb_http_feed_queued_items", "gauge",
         "Items published and not yet read by push feed clients",
         static_cast<double>(f.queued_items));
}

void ListenerMetrics(MetricsText& m, const ListenerStats& l) {
  Single(m, "uwb_http_connections_open", "gauge", "HTTP connections open",
         static_cast<double>(l.connections_open));
  Single(m, "uwb_http_connections_total", "counter", "HTTP connections accepted and served",
         static_cast<double>(l.connections_total));
  m.Family("uwb_http_connections_refused_total", "counter",
           "HTTP connections refused at once, by the limit they were over");
  m.Sample({{"reason", "connection_limit"}}, static_cast<double>(l.refused_connection_limit));
  m.Sample({{"reason", "client_limit"}}, static_cast<double>(l.refused_client_limit));
  m.Family("uwb_http_connections_dropped_total", "counter",
           "HTTP connections dropped for a deadline their client missed, or as the longest "
           "waiting at the connection limit (overload)");
  m.Sample({{"reason", "header_timeout"}}, static_cast<double>(l.dropped_header_timeout));
  m.Sample({{"reason", "body_timeout"}}, static_cast<double>(l.dropped_body_timeout));
  m.Sample({{"reason", "write_timeout"}}, static_cast<double>(l.dropped_write_timeout));
  m.Sample({{"reason", "overload"}}, static_cast<double>(l.dropped_overload));
  m.Family("uwb_http_requests_rejected_total", "counter",
           "HTTP requests answered with an error before any route ran, by reason");
  m.Sample({{"reason", "header_too_large"}}, static_cast<double>(l.rejected_header_too_large));
  m.Sample({{"reason", "body_too_large"}}, static_cast<double>(l.rejected_body_too_large));
  m.Sample({{"reason", "malformed"}}, static_cast<double>(l.rejected_malformed));
  m.Sample({{"reason", "busy"}}, static_cast<double>(l.rejected_busy));
}

void MqttMetrics(MetricsText& m, const v1::MqttPublisherStats& s) {
  Single(m, "uwb_mqtt_connected", "gauge", "1 while connected to the MQTT broker, else 0",
         s.connected() ? 1 : 0);
  const struct {
    const char* name;
    const char* help;
    int64_t value;
  } counters[] = {
      {"uwb_mqtt_connects_total", "MQTT sessions established", s.connects()},
      {"uwb_mqtt_connect_failures_total", "MQTT connection attempts refused or unreachable",
       s.connect_failures()},
      {"uwb_mqtt_disconnects_total", "MQTT sessions lost", s.disconnects()},
      {"uwb_mqtt_locations_queued_total", "Tag locations queued for the broker",
       s.locations_queued()},
      {"uwb_mqtt_locations_overwritten_total",
       "Queued tag locations replaced by a newer fix of the same tag (latest wins)",
       s.locations_overwritten()},
      {"uwb_mqtt_locations_dropped_total", "Queued tag locations dropped (the queue was full)",
       s.locations_dropped()},
      {"uwb_mqtt_locations_missed_total",
       "Fixes the MQTT publisher read too late from the tracker (it fell behind)",
       s.locations_missed()},
      {"uwb_mqtt_events_queued_total", "Zone events queued for the broker", s.events_queued()},
      {"uwb_mqtt_events_dropped_total", "Zone events dropped (the queue was full of events)",
       s.events_dropped()},
      {"uwb_mqtt_messages_published_total", "Messages handed to the MQTT client library",
       s.messages_published()},
      {"uwb_mqtt_publish_errors_total", "Messages the MQTT client library refused",
       s.publish_errors()},
  };
  for (const auto& c : counters) Single(m, c.name, "counter", c.help, static_cast<double>(c.value));
  Single(m, "uwb_mqtt_queue_depth", "gauge", "Messages waiting for the MQTT broker",
         static_cast<double>(s.queue_depth()));
}

void ZoneMetrics(MetricsText& m, const zones::ZoneMonitor& monitor, storage::Store& store) {
  const zones::ZoneMonitorStats z = monitor.stats();
  Single(m, "uwb_zone_fixes_total", "counter", "Fixes the zone monitor evaluated",
         static_cast<double>(z.fixes));
  Single(m, "uwb_zone_fixes_skipped_total", "counter",
         "Fixes the zone monitor missed (it fell behind the tracker)",
         static_cast<double>(z.fixes_skipped));
  Single(m, "uwb_zone_events_total", "counter", "Zone enter and exit events published",
         static_cast<double>(z.events));
  Single(m, "uwb_zone_events_not_stored_total", "counter",
         "Zone events published but refused by the database",
         static_cast<double>(z.events_not_stored));
  absl::StatusOr<std::vector<zones::ZoneRecord>> zones = store.zones().ListZones();
  if (!zones.ok()) {
    Log(LogLevel::kWarning, "http.metrics_zones_failed",
        {{"error", std::string(zones.status().message())}});
    return;
  }
  m.Family("uwb_zone_occupants", "gauge", "Tags inside each zone now");
  for (const zones::ZoneRecord& zone : *zones) {
    m.Sample({{"zone", zone.zone.id}}, static_cast<double>(zone.occupants.size()));
  }
}

void JobMetrics(MetricsText& m, storage::Store& store) {
  absl::StatusOr<std::vector<calibration::CalibrationJob>> jobs = store.calibrations().ListJobs();
  if (!jobs.ok()) {
    Log(LogLevel::kWarning, "http.metrics_jobs_failed",
        {{"error", std::string(jobs.status().message())}});
    return;  // the scrape still gets every other metric
  }
  std::map<std::string, int64_t> by_status;
  struct Durations {
    std::array<int64_t, kJobDurationBoundsS.size() + 1> counts{};
    double sum_s = 0;
  };
  std::map<std::string, Durations> durations;
  for (const calibration::CalibrationJob& job : *jobs) {
    const std::string status = calibration::JobStatusName(job.status);
    ++by_status[status];
    if (!job.started_ns || !job.finished_ns) continue;
    const double seconds = static_cast<double>(*job.finished_ns - *job.started_ns) * 1e-9;
    Durations& d = durations[status];
    ++d.counts[static_cast<size_t>(
        std::lower_bound(kJobDurationBoundsS.begin(), kJobDurationBoundsS.end(), seconds) -
        kJobDurationBoundsS.begin())];
    d.sum_s += seconds;
  }
  m.Family("uwb_calibration_jobs", "gauge", "Calibration jobs in the database, by status");
  for (const auto& [status, n] : by_status) m.Sample({{"status", status}}, static_cast<double>(n));
  m.Family("uwb_calibration_job_duration_seconds", "histogram",
           "Run time of finished calibration jobs in the database, by final status");
  for (const auto& [status, d] : durations) {
    m.Histogram({{"status", status}}, kJobDurationBoundsS, d.counts, d.sum_s);
  }
}

}  // namespace

std::string RenderMetrics(const MetricsSources& sources, bool ready) {
  MetricsText m;
  Single(m, "uwb_ready", "gauge", "1 while the server takes writes (readiness), else 0",
         ready ? 1 : 0);
  IngestMetrics(m, *sources.ingest);
  StoreMetrics(m, *sources.store);
  TrackerMetrics(m, *sources.tracker);
  m.Family("uwb_streams_open", "gauge",
           "Long-lived gRPC calls (ingest streams, watches) open now, by role");
  for (const edge::Role role : {edge::Role::kGateway, edge::Role::kOperator, edge::Role::kViewer}) {
    m.Sample({{"role", edge::RoleName(role)}}, sources.limits->open(role));
  }
  DescriptorMetrics(m);
  FeedMetrics(m, *sources.feed);
  if (sources.listener != nullptr) ListenerMetrics(m, *sources.listener);
  if (sources.zones != nullptr) ZoneMetrics(m, *sources.zones, *sources.store);
  if (sources.mqtt_stats) MqttMetrics(m, sources.mqtt_stats());
  JobMetrics(m, *sources.store);
  return m.text();
}

}  // namespace uwb::http
