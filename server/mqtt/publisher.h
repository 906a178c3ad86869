// Publishes a site's live positions, calibration activations, zone events and the server's
// presence to an MQTT broker (Eclipse Mosquitto's client library). It watches the tracker
// like any position watcher, on its own thread, and hands messages to the connection through
// the bounded latest-wins Outbox, so neither ingest nor the tracker ever waits for the broker:
// while the broker is slow or away, a tag's newer fix replaces its queued one and what is
// dropped is counted, logged and published in .../server/stats. Reconnects with exponential
// backoff. Thread-safe.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "google/protobuf/message.h"
#include "server/live/position_tracker.h"
#include "server/mqtt/options.h"
#include "server/mqtt/outbox.h"
#include "server/mqtt/topics.h"
#include "storage/store.h"
#include "uwb/v1/mqtt.pb.h"

struct mosquitto;

namespace uwb::mqtt {

class MqttPublisher {
 public:
  // INVALID_ARGUMENT for options ValidateOptions refuses. An unreachable broker or refused
  // credentials are not errors: they are logged and retried with backoff while the server runs.
  static absl::StatusOr<std::unique_ptr<MqttPublisher>> Start(MqttOptions options,
                                                              live::PositionTracker& tracker,
                                                              storage::Store& store);
  ~MqttPublisher();  // Stop()

  // Queues `event` as JSON on <prefix>/<site>/zones/<zone_id>/events (QoS --mqtt-qos, not
  // retained). Never blocks; events are never coalesced, and one is dropped (counted in
  // events_dropped, logged) only when the whole outbox holds events. INVALID_ARGUMENT when
  // `zone_id` cannot be a topic level or the message cannot be printed as JSON (counted in
  // publish_errors).
  absl::Status PublishZoneEvent(const std::string& zone_id, const google::protobuf::Message& event);

  // Sends what is queued while connected for up to `flush`, publishes the retained "offline",
  // disconnects and joins the threads. Call before the tracker is destroyed. Idempotent.
  void Stop(std::chrono::milliseconds flush = std::chrono::milliseconds(500));

  v1::MqttPublisherStats stats() const;
  const Topics& topics() const { return topics_; }

 private:
  MqttPublisher(MqttOptions options, live::PositionTracker& tracker, storage::Store& store);

  void WatchTracker();  // tracker -> outbox; polls the active calibration; stats
  void Send();          // outbox -> client library
  void RunNetwork();    // the connection: connect, loop, back off, reconnect
  void PollCalibration();
  void QueueStats();
  void LogDrops(bool final);
  // Presence, the active calibration and the stats: latest-wins, sent before any location and
  // never dropped for them (there are only these three).
  enum Control { kStatus = 0, kCalibration = 1, kStats = 2 };
  void PutControl(Control slot, OutboxMessage message);
  bool WaitStop(std::chrono::milliseconds timeout);

  static void OnConnect(mosquitto*, void* self, int rc);
  static void OnDisconnect(mosquitto*, void* self, int rc);
  static void OnPublish(mosquitto*, void* self, int mid);

  const MqttOptions options_;
  const Topics topics_;
  live::PositionTracker& tracker_;
  storage::Store& store_;
  mosquitto* client_ = nullptr;

  mutable std::mutex mu_;
  std::condition_variable send_cv_, stop_cv_;
  Outbox outbox_;                             // guarded by mu_
  std::map<Control, OutboxMessage> control_;  // guarded by mu_
  v1::MqttPublisherStats counters_;  // guarded by mu_ (the outbox's counters are added on read)
  bool connected_ = false;           // guarded by mu_
  int in_flight_ = 0;                // guarded by mu_
  std::string calibration_json_;     // guarded by mu_: republished on every connect
  bool stopping_ = false;            // guarded by mu_: watcher ends, sender drains
  std::chrono::steady_clock::time_point flush_deadline_;  // guarded by mu_
  std::atomic<bool> closing_{false};  // the network thread says offline and ends
  bool stopped_ = false;              // Stop() ran (Stop's caller thread)

  // Network thread only.
  std::chrono::milliseconds backoff_;
  bool session_up_ = false;

  // Watcher thread only.
  int64_t last_job_id_ = -1, last_activated_ns_ = -1;
  int64_t logged_drops_ = 0;

  std::thread watcher_, sender_, network_;
};

}  // namespace uwb::mqtt
