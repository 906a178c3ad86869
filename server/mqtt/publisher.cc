#include "server/mqtt/publisher.h"

#include <mosquitto.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <mutex>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/time_util.h"
#include "proto/json.h"
#include "server/core/status_macros.h"
#include "server/mqtt/payloads.h"
#include "server/util/log.h"
#include "server/util/thread_name.h"

namespace uwb::mqtt {
namespace {

using std::chrono::milliseconds;
using std::chrono::steady_clock;

constexpr char kOnline[] = "online";
constexpr char kOffline[] = "offline";
constexpr int kPresenceQos = 1;
constexpr size_t kSendBatch = 64;  // messages taken from the outbox per lock

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string ConnackHint(int rc) {
  // MQTT 3.1.1 CONNACK codes 4 and 5: the broker's password file or ACL refused us.
  if (rc == 4 || rc == 5) {
    return "check --mqtt-username and --mqtt-password-file against the broker's password file "
           "and ACL";
  }
  if (rc == 2) return "the broker refused --mqtt-client-id";
  return "see the broker's log";
}

}  // namespace

absl::StatusOr<std::unique_ptr<MqttPublisher>> MqttPublisher::Start(MqttOptions options,
                                                                    live::PositionTracker& tracker,
                                                                    storage::Store& store) {
  UWB_RETURN_IF_ERROR(ValidateOptions(options));
  static std::once_flag init;
  std::call_once(init, [] { mosquitto_lib_init(); });
  std::unique_ptr<MqttPublisher> p(new MqttPublisher(std::move(options), tracker, store));
  const MqttOptions& o = p->options_;
  const std::string id = o.client_id.empty() ? absl::StrCat("uwb-server-", o.site) : o.client_id;
  p->client_ = mosquitto_new(id.c_str(), /*clean_session=*/true, p.get());
  if (p->client_ == nullptr) return absl::ResourceExhaustedError("mosquitto_new failed");
  mosquitto_threaded_set(p->client_, true);  // we publish from the sender thread
  mosquitto_max_inflight_messages_set(p->client_, static_cast<unsigned>(o.max_in_flight));
  // Nagle's algorithm would hold each small location message up to 40 ms for the broker's ack
  // of the previous one.
  mosquitto_int_option(p->client_, MOSQ_OPT_TCP_NODELAY, 1);
  mosquitto_connect_callback_set(p->client_, &MqttPublisher::OnConnect);
  mosquitto_disconnect_callback_set(p->client_, &MqttPublisher::OnDisconnect);
  mosquitto_publish_callback_set(p->client_, &MqttPublisher::OnPublish);
  const std::string status = p->topics_.Status();
  int rc = mosquitto_will_set(p->client_, status.c_str(), sizeof kOffline - 1, kOffline,
                              kPresenceQos, /*retain=*/true);
  if (rc == MOSQ_ERR_SUCCESS && !o.username.empty()) {
    rc = mosquitto_username_pw_set(p->client_, o.username.c_str(),
                                   o.password.empty() ? nullptr : o.password.c_str());
  }
  if (rc == MOSQ_ERR_SUCCESS && o.broker.tls) {
    rc = mosquitto_tls_set(p->client_, o.tls_ca.empty() ? nullptr : o.tls_ca.c_str(),
                           o.tls_ca.empty() ? "/etc/ssl/certs" : nullptr,
                           o.tls_cert.empty() ? nullptr : o.tls_cert.c_str(),
                           o.tls_key.empty() ? nullptr : o.tls_key.c_str(), nullptr);
  }
  if (rc != MOSQ_ERR_SUCCESS) {
    return absl::InvalidArgumentError(
        absl::StrCat("MQTT client setup failed: ", mosquitto_strerror(rc)));
  }
  p->PollCalibration();  // so that the first session publishes it
  p->watcher_ = std::thread([raw = p.get()] {
    NameThisThread("uwb-mqtt-watch");
    raw->WatchTracker();
  });
  p->sender_ = std::thread([raw = p.get()] {
    NameThisThread("uwb-mqtt-send");
    raw->Send();
  });
  p->network_ = std::thread([raw = p.get()] {
    NameThisThread("uwb-mqtt-net");
    raw->RunNetwork();
  });
  Log(LogLevel::kInfo, "mqtt.started",
      {{"broker",
        absl::StrCat(o.broker.tls ? "mqtts://" : "mqtt://", o.broker.host, ":", o.broker.port)},
       {"topics", absl::StrCat(o.prefix, "/", o.site, "/#")},
       {"client_id", id},
       {"qos", o.qos},
       {"location_qos", o.location_qos},
       {"retain", o.retain ? "true" : "false"},
       {"queue", static_cast<int64_t>(o.queue_capacity)}});
  return p;
}

MqttPublisher::MqttPublisher(MqttOptions options, live::PositionTracker& tracker,
                             storage::Store& store)
    : options_(std::move(options)),
      topics_(options_.prefix, options_.site),
      tracker_(tracker),
      store_(store),
      outbox_(options_.queue_capacity),
      backoff_(options_.reconnect_min) {
  counters_.set_site(options_.site);
}

MqttPublisher::~MqttPublisher() {
  Stop();
  if (client_ != nullptr) mosquitto_destroy(client_);
}

void MqttPublisher::PutControl(Control slot, OutboxMessage message) {
  {
    std::lock_guard lock(mu_);
    control_[slot] = std::move(message);
  }
  send_cv_.notify_one();
}

absl::Status MqttPublisher::PublishZoneEvent(const std::string& zone_id,
                                             const google::protobuf::Message& event) {
  UWB_RETURN_IF_ERROR(ValidateTopicLevel("zone_id", zone_id));
  absl::StatusOr<std::string> json = proto_json::Print(event);
  bool dropped = false;
  {
    std::lock_guard lock(mu_);
    if (!json.ok()) {
      counters_.set_publish_errors(counters_.publish_errors() + 1);
      return json.status();
    }
    dropped = !outbox_.PutEvent({topics_.ZoneEvents(zone_id), *std::move(json), options_.qos,
                                 /*retain=*/false, /*key=*/"", std::nullopt});
  }
  send_cv_.notify_one();
  if (dropped) {
    Log(LogLevel::kWarning, "mqtt.event_dropped",
        {{"zone", zone_id},
         {"why", "the outbox is full of events (broker away?); the oldest was dropped"},
         {"events_dropped", stats().events_dropped()}});
  }
  return absl::OkStatus();
}

bool MqttPublisher::WaitStop(milliseconds timeout) {
  std::unique_lock lock(mu_);
  return stop_cv_.wait_for(lock, timeout, [this] { return stopping_; });
}

void MqttPublisher::WatchTracker() {
  uint64_t cursor = 0;
  auto next_poll = steady_clock::now() + options_.calibration_poll;
  auto next_stats = steady_clock::now() + options_.stats_interval;
  for (;;) {
    {
      std::lock_guard lock(mu_);
      if (stopping_) return;
    }
    const uint64_t before = cursor;
    std::vector<PositionFix> fixes = tracker_.WaitForFixes(
        &cursor, std::min<milliseconds>(options_.calibration_poll, milliseconds(100)));
    const int64_t missed =
        static_cast<int64_t>(cursor - before) - static_cast<int64_t>(fixes.size());
    if (fixes.empty() && tracker_.stopped() && WaitStop(milliseconds(100))) return;
    std::vector<OutboxMessage> messages;
    messages.reserve(fixes.size());
    for (PositionFix& f : fixes) {
      std::string topic = topics_.Location(f.tag);
      std::string key = f.tag;
      messages.push_back({std::move(topic), "", options_.location_qos, options_.retain,
                          std::move(key), std::move(f)});
    }
    {
      std::lock_guard lock(mu_);
      counters_.set_locations_missed(counters_.locations_missed() + std::max<int64_t>(missed, 0));
      for (OutboxMessage& m : messages) outbox_.PutLatest(std::move(m));
    }
    if (!messages.empty()) send_cv_.notify_one();
    const auto now = steady_clock::now();
    if (now >= next_poll) {
      PollCalibration();
      next_poll = now + options_.calibration_poll;
    }
    if (now >= next_stats) {
      QueueStats();
      LogDrops(/*final=*/false);
      next_stats = now + options_.stats_interval;
    }
  }
}

void MqttPublisher::PollCalibration() {
  // Polled rather than hooked into ActivateCalibration: the store is the one source of truth
  // (a restore or another activation path is seen too) and the RPC layer stays unaware of MQTT.
  // One indexed read a second costs nothing next to ingest.
  absl::StatusOr<std::optional<storage::ActiveCalibration>> active =
      store_.calibrations().GetActive();
  if (!active.ok()) {
    Log(LogLevel::kWarning, "mqtt.calibration_read_failed",
        {{"error", std::string(active.status().message())}});
    return;
  }
  const int64_t job_id = active->has_value() ? (*active)->job_id : 0;
  const int64_t activated_ns = active->has_value() ? (*active)->activated_ns : 0;
  if (job_id == last_job_id_ && activated_ns == last_activated_ns_) return;
  last_job_id_ = job_id;
  last_activated_ns_ = activated_ns;
  std::optional<calibration::CalibrationJob> job;
  int devices = 0;
  if (job_id != 0) {
    if (auto j = store_.calibrations().GetJob(job_id); j.ok()) job = *j;
    if (auto r = store_.calibrations().GetResult(job_id); r.ok()) {
      devices = static_cast<int>(r->devices.size());
    }
  }
  absl::StatusOr<std::string> json =
      proto_json::Print(CalibrationMessage(options_.site, *active, job ? &*job : nullptr, devices));
  if (!json.ok()) return;
  {
    std::lock_guard lock(mu_);
    calibration_json_ = *json;
  }
  PutControl(kCalibration, {topics_.CalibrationActive(), *std::move(json), options_.qos,
                            /*retain=*/true, "", std::nullopt});
}

v1::MqttPublisherStats MqttPublisher::stats() const {
  std::lock_guard lock(mu_);
  v1::MqttPublisherStats s = counters_;
  *s.mutable_time() = google::protobuf::util::TimeUtil::NanosecondsToTimestamp(NowNs());
  s.set_connected(connected_);
  const OutboxStats& o = outbox_.stats();
  s.set_locations_queued(o.latest_queued);
  s.set_locations_overwritten(o.latest_overwritten);
  s.set_locations_dropped(o.latest_dropped);
  s.set_events_queued(o.events_queued);
  s.set_events_dropped(o.events_dropped);
  s.set_queue_depth(static_cast<int64_t>(outbox_.size() + control_.size()));
  return s;
}

void MqttPublisher::QueueStats() {
  absl::StatusOr<std::string> json = proto_json::Print(stats());
  if (!json.ok()) return;
  PutControl(kStats,
             {topics_.Stats(), *std::move(json), options_.qos, /*retain=*/false, "", std::nullopt});
}

void MqttPublisher::LogDrops(bool final) {
  const v1::MqttPublisherStats s = stats();
  const int64_t drops =
      s.locations_overwritten() + s.locations_dropped() + s.locations_missed() + s.events_dropped();
  if (!final && drops == logged_drops_) return;
  logged_drops_ = drops;
  Log(final ? LogLevel::kInfo : LogLevel::kWarning, final ? "mqtt.stopped" : "mqtt.dropped",
      {{"published", s.messages_published()},
       {"locations_queued", s.locations_queued()},
       {"locations_overwritten", s.locations_overwritten()},
       {"locations_dropped", s.locations_dropped()},
       {"locations_missed", s.locations_missed()},
       {"events_dropped", s.events_dropped()},
       {"publish_errors", s.publish_errors()},
       {"connects", s.connects()},
       {"queue_depth", s.queue_depth()}});
}

void MqttPublisher::Send() {
  std::unique_lock lock(mu_);
  for (;;) {
    auto ready = [this] {
      return connected_ && in_flight_ < options_.max_in_flight &&
             (!control_.empty() || !outbox_.empty());
    };
    if (stopping_) {
      // Flushing: send while connected, until empty or the deadline.
      send_cv_.wait_until(lock, flush_deadline_, [&] {
        return ready() || !connected_ || (control_.empty() && outbox_.empty());
      });
      if (!ready() || steady_clock::now() >= flush_deadline_) return;
    } else {
      send_cv_.wait(lock, [&] { return stopping_ || ready(); });
      if (!ready()) continue;
    }
    // A few at a time per lock: one hand-over per message would cost more than the message.
    struct Taken {
      std::optional<Control> slot;
      OutboxMessage message;
    };
    std::vector<Taken> batch;
    while (batch.size() < kSendBatch && in_flight_ < options_.max_in_flight &&
           (!control_.empty() || !outbox_.empty())) {
      Taken t;
      if (!control_.empty()) {
        t.slot = control_.begin()->first;
        t.message = std::move(control_.begin()->second);
        control_.erase(control_.begin());
      } else {
        t.message = *outbox_.Pop();
      }
      ++in_flight_;
      batch.push_back(std::move(t));
    }
    lock.unlock();
    int64_t published = 0, errors = 0;
    size_t sent = 0;
    int last_error = MOSQ_ERR_SUCCESS;
    std::string failed_topic;
    for (; sent < batch.size(); ++sent) {
      OutboxMessage& m = batch[sent].message;
      if (m.fix) {  // built now: only the fixes that are sent cost their JSON
        absl::StatusOr<std::string> json =
            proto_json::Print(LocationMessage(options_.site, *m.fix));
        if (!json.ok()) {  // cannot happen for our own message (no Any); counted if it does
          ++errors;
          continue;
        }
        m.payload = *std::move(json);
      }
      const int rc =
          mosquitto_publish(client_, nullptr, m.topic.c_str(), static_cast<int>(m.payload.size()),
                            m.payload.data(), m.qos, m.retain);
      if (rc == MOSQ_ERR_SUCCESS) {
        ++published;
      } else if (rc == MOSQ_ERR_NO_CONN) {
        break;  // the session just ended: this one and the rest wait for the next
      } else {
        ++errors;
        last_error = rc;
        failed_topic = m.topic;
      }
    }
    lock.lock();
    in_flight_ -= static_cast<int>(batch.size() - static_cast<size_t>(published));
    in_flight_ = std::max(in_flight_, 0);
    counters_.set_messages_published(counters_.messages_published() + published);
    counters_.set_publish_errors(counters_.publish_errors() + errors);
    if (sent < batch.size()) {
      connected_ = false;
      for (size_t k = batch.size(); k-- > sent;) {  // newest first: PutBack goes to the front
        if (!batch[k].slot) {
          outbox_.PutBack(std::move(batch[k].message));
        } else {
          control_.try_emplace(*batch[k].slot, std::move(batch[k].message));
        }
      }
    }
    if (last_error != MOSQ_ERR_SUCCESS) {
      lock.unlock();
      Log(LogLevel::kWarning, "mqtt.publish_failed",
          {{"topic", failed_topic}, {"error", mosquitto_strerror(last_error)}, {"failed", errors}});
      lock.lock();
    }
  }
}

void MqttPublisher::OnConnect(mosquitto*, void* self, int rc) {
  auto* p = static_cast<MqttPublisher*>(self);
  if (rc != 0) {
    {
      std::lock_guard lock(p->mu_);
      p->counters_.set_connect_failures(p->counters_.connect_failures() + 1);
    }
    Log(LogLevel::kError, "mqtt.connect_refused",
        {{"broker", absl::StrCat(p->options_.broker.host, ":", p->options_.broker.port)},
         {"reason", mosquitto_connack_string(rc)},
         {"hint", ConnackHint(rc)},
         {"retry_in_ms", static_cast<int64_t>(p->backoff_.count())}});
    return;
  }
  p->session_up_ = true;
  p->backoff_ = p->options_.reconnect_min;
  std::string calibration;
  int64_t connects = 0;
  {
    std::lock_guard lock(p->mu_);
    p->connected_ = true;
    p->in_flight_ = 0;
    p->counters_.set_connects(p->counters_.connects() + 1);
    connects = p->counters_.connects();
    calibration = p->calibration_json_;
    // Presence first; the calibration again, as a broker without persistence lost it.
    if (!calibration.empty()) {
      p->control_.try_emplace(
          kCalibration, OutboxMessage{p->topics_.CalibrationActive(), calibration, p->options_.qos,
                                      /*retain=*/true, "", std::nullopt});
    }
    p->control_[kStatus] = {p->topics_.Status(), kOnline, kPresenceQos,
                            /*retain=*/true,     "",      std::nullopt};
  }
  p->send_cv_.notify_one();
  Log(LogLevel::kInfo, "mqtt.connected",
      {{"broker", absl::StrCat(p->options_.broker.host, ":", p->options_.broker.port)},
       {"session", connects}});
}

void MqttPublisher::OnDisconnect(mosquitto*, void* self, int rc) {
  auto* p = static_cast<MqttPublisher*>(self);
  bool was_connected = false;
  {
    std::lock_guard lock(p->mu_);
    was_connected = p->connected_;
    p->connected_ = false;
    p->in_flight_ = 0;  // QoS 0 packets not yet written are gone; QoS 1-2 are resent
    if (was_connected) p->counters_.set_disconnects(p->counters_.disconnects() + 1);
  }
  if (was_connected && !p->closing_) {
    Log(LogLevel::kWarning, "mqtt.disconnected",
        {{"broker", absl::StrCat(p->options_.broker.host, ":", p->options_.broker.port)},
         {"reason", rc == 0 ? "closed" : mosquitto_strerror(rc)},
         {"retry_in_ms", static_cast<int64_t>(p->backoff_.count())}});
  }
}

void MqttPublisher::OnPublish(mosquitto*, void* self, int) {
  auto* p = static_cast<MqttPublisher*>(self);
  bool wake = false;
  {
    std::lock_guard lock(p->mu_);
    // The sender waits for an ack only when every slot is taken (or while flushing at stop);
    // waking it for every ack would cost a context switch per message.
    wake = p->in_flight_ >= p->options_.max_in_flight || p->stopping_;
    p->in_flight_ = std::max(p->in_flight_ - 1, 0);
  }
  if (wake) p->send_cv_.notify_one();
}

void MqttPublisher::RunNetwork() {
  const BrokerAddress& b = options_.broker;
  int64_t attempt = 0;
  while (!closing_) {
    ++attempt;
    session_up_ = false;
    int rc = mosquitto_connect_async(client_, b.host.c_str(), b.port, options_.keepalive_s);
    while (rc == MOSQ_ERR_SUCCESS && !closing_) rc = mosquitto_loop(client_, 100, 1);
    if (closing_) break;
    if (!session_up_) {
      // Unreachable or refused before a session (a refusal was logged by OnConnect).
      std::lock_guard lock(mu_);
      if (rc != MOSQ_ERR_CONN_REFUSED) {
        counters_.set_connect_failures(counters_.connect_failures() + 1);
      }
    }
    if (!session_up_ && rc != MOSQ_ERR_CONN_REFUSED) {
      Log(attempt == 1 ? LogLevel::kWarning : LogLevel::kDebug, "mqtt.connect_failed",
          {{"broker", absl::StrCat(b.host, ":", b.port)},
           {"error", rc == MOSQ_ERR_ERRNO ? std::strerror(errno) : mosquitto_strerror(rc)},
           {"attempt", attempt},
           {"retry_in_ms", static_cast<int64_t>(backoff_.count())}});
    }
    {
      std::lock_guard lock(mu_);
      connected_ = false;
    }
    // Backoff, woken early by Stop.
    const auto until = steady_clock::now() + backoff_;
    while (!closing_ && steady_clock::now() < until) {
      std::this_thread::sleep_for(std::min<milliseconds>(
          milliseconds(20), std::chrono::duration_cast<milliseconds>(until - steady_clock::now())));
    }
    backoff_ = std::min(backoff_ * 2, options_.reconnect_max);
  }
  // A clean stop: say offline ourselves (the broker sends the will only on a lost connection).
  bool connected = false;
  {
    std::lock_guard lock(mu_);
    connected = connected_;
  }
  if (connected) {
    const std::string status = topics_.Status();
    mosquitto_publish(client_, nullptr, status.c_str(), sizeof kOffline - 1, kOffline, kPresenceQos,
                      /*retain=*/true);
    mosquitto_disconnect(client_);
    const auto deadline = steady_clock::now() + milliseconds(1000);
    while (steady_clock::now() < deadline && mosquitto_loop(client_, 50, 1) == MOSQ_ERR_SUCCESS) {
    }
  }
}

void MqttPublisher::Stop(milliseconds flush) {
  if (stopped_) return;
  stopped_ = true;
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
    flush_deadline_ = steady_clock::now() + flush;
  }
  stop_cv_.notify_all();
  send_cv_.notify_all();
  if (watcher_.joinable()) watcher_.join();
  if (sender_.joinable()) sender_.join();
  closing_ = true;
  if (network_.joinable()) network_.join();
  LogDrops(/*final=*/true);
}

}  // namespace uwb::mqtt
