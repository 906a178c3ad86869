// The MQTT publisher's configuration and its checks: the broker URL (mqtt://host[:port] or
// mqtts://host[:port]), QoS, queue size, TLS files, the password file. Every error names the
// field (a flag or its UWB_* variable), the value and what is accepted. Pure but for reading
// the named files.
#pragma once

#include <chrono>
#include <cstddef>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace uwb::mqtt {

struct BrokerAddress {
  std::string host;  // without brackets for IPv6
  int port = 1883;
  bool tls = false;
};

// mqtt://host[:port] (default 1883) or mqtts://host[:port] (8883); host may be [ipv6]. No
// credentials, path or query in the URL.
absl::StatusOr<BrokerAddress> ParseBrokerUrl(const std::string& field, const std::string& url);

// The first line of `path` (a trailing "\r\n" or "\n" removed); refused when unreadable or
// empty. `*world_readable` says whether group or others may read it (the caller warns).
absl::StatusOr<std::string> ReadPasswordFile(const std::string& field, const std::string& path,
                                             bool* world_readable);

struct MqttOptions {
  BrokerAddress broker;
  std::string prefix = "uwb";
  std::string site = "site";
  // Tag locations are latest-wins and retained, so QoS 0 by default: a lost one is replaced
  // by the next fix within 0.1 s, and QoS 1's acknowledgements let a busy broker stall the
  // stream for hundreds of milliseconds (measured by tests/bench/mqtt_bench). Zone events,
  // calibration and stats are each one of a kind: `qos` (1), the will and status use 1.
  int location_qos = 0;
  int qos = 1;
  bool retain = true;     // retain tag locations (calibration and status always are)
  std::string client_id;  // "" -> uwb-server-<site>
  std::string username;   // "" -> anonymous
  std::string password;   // read from the password file, never a flag
  std::string tls_ca;     // PEM CA file; "" with mqtts -> the system's CAs
  std::string tls_cert;   // client certificate and key (both or neither)
  std::string tls_key;
  size_t queue_capacity = 10000;  // messages waiting for the broker
  int keepalive_s = 30;
  std::chrono::milliseconds reconnect_min{250};  // backoff doubles up to reconnect_max
  std::chrono::milliseconds reconnect_max{10000};
  std::chrono::milliseconds calibration_poll{1000};  // how often the active calibration is read
  std::chrono::milliseconds stats_interval{10000};   // <prefix>/<site>/server/stats
  // Messages handed to the client library and not yet written (QoS 0) or acknowledged (QoS
  // 1, 2); beyond it they wait in the outbox, where a tag's newer fix replaces its older one.
  int max_in_flight = 1000;
};

// Everything about `options` that can be checked without a broker (QoS 0-2, queue >= 1,
// topic levels, TLS files readable and only with mqtts, key and certificate together).
absl::Status ValidateOptions(const MqttOptions& options);

}  // namespace uwb::mqtt
