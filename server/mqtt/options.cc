#include "server/mqtt/options.h"

#include <sys/stat.h>

#include <fstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "server/core/status_macros.h"
#include "server/mqtt/topics.h"

namespace uwb::mqtt {
namespace {

absl::Status Readable(const std::string& field, const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": '", path, "' cannot be read; give a readable PEM file"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<BrokerAddress> ParseBrokerUrl(const std::string& field, const std::string& url) {
  auto refuse = [&](const std::string& why) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": '", url, "' is not accepted (", why,
                     "); use mqtt://host[:port] (default 1883) or mqtts://host[:port] (TLS, "
                     "default 8883)"));
  };
  BrokerAddress a;
  absl::string_view rest = url;
  if (absl::ConsumePrefix(&rest, "mqtts://")) {
    a.tls = true;
    a.port = 8883;
  } else if (!absl::ConsumePrefix(&rest, "mqtt://")) {
    return refuse("scheme must be mqtt:// or mqtts://");
  }
  if (rest.find('@') != absl::string_view::npos) {
    return refuse("no credentials in the URL: use --mqtt-username and --mqtt-password-file");
  }
  if (rest.find_first_of("/?#") != absl::string_view::npos) {
    return refuse("no path or query");
  }
  absl::string_view port;
  if (absl::ConsumePrefix(&rest, "[")) {
    const size_t close = rest.find(']');
    if (close == absl::string_view::npos) return refuse("'[' without ']'");
    a.host = std::string(rest.substr(0, close));
    rest.remove_prefix(close + 1);
    if (!rest.empty() && !absl::ConsumePrefix(&rest, ":")) return refuse("junk after ']'");
    port = rest;
    if (rest.empty() && url.back() == ':') return refuse("empty port");
  } else {
    const size_t colon = rest.rfind(':');
    if (colon != absl::string_view::npos) {
      port = rest.substr(colon + 1);
      if (port.empty()) return refuse("empty port");
      rest = rest.substr(0, colon);
    }
    if (rest.find(':') != absl::string_view::npos) return refuse("IPv6 hosts go in [brackets]");
    a.host = std::string(rest);
  }
  if (a.host.empty()) return refuse("no host");
  if (!port.empty()) {
    int p = 0;
    if (!absl::SimpleAtoi(port, &p) || p < 1 || p > 65535) return refuse("port must be 1-65535");
    a.port = p;
  }
  return a;
}

absl::StatusOr<std::string> ReadPasswordFile(const std::string& field, const std::string& path,
                                             bool* world_readable) {
  std::ifstream in(path);
  if (!in) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": '", path, "' cannot be read; give a file holding the broker password"));
  }
  std::string line;
  std::getline(in, line);
  absl::string_view password = line;
  absl::ConsumeSuffix(&password, "\r");
  if (password.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": '", path, "' has an empty first line; write the password on it"));
  }
  struct stat st {};
  *world_readable = stat(path.c_str(), &st) == 0 && (st.st_mode & (S_IRWXG | S_IRWXO)) != 0;
  return std::string(password);
}

absl::Status ValidateOptions(const MqttOptions& o) {
  UWB_RETURN_IF_ERROR(ValidateTopicPrefix("--mqtt-prefix", o.prefix));
  UWB_RETURN_IF_ERROR(ValidateTopicLevel("--mqtt-site", o.site));
  for (const auto& [field, qos] :
       {std::pair{"--mqtt-qos", o.qos}, std::pair{"--mqtt-location-qos", o.location_qos}}) {
    if (qos < 0 || qos > 2) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": '", qos, "' is not accepted; use 0, 1 or 2"));
    }
  }
  if (o.queue_capacity < 1) {
    return absl::InvalidArgumentError("--mqtt-queue: '0' is not accepted; use at least 1");
  }
  if (o.client_id.size() > 23 * 10) {
    return absl::InvalidArgumentError(absl::StrCat("--mqtt-client-id: '", o.client_id,
                                                   "' is not accepted; use at most 230 "
                                                   "characters (brokers may require 23)"));
  }
  const bool any_tls = !o.tls_ca.empty() || !o.tls_cert.empty() || !o.tls_key.empty();
  if (any_tls && !o.broker.tls) {
    return absl::InvalidArgumentError(
        "--mqtt-tls-ca, --mqtt-tls-cert and --mqtt-tls-key need an mqtts:// --mqtt-url");
  }
  if (o.tls_cert.empty() != o.tls_key.empty()) {
    return absl::InvalidArgumentError(
        "--mqtt-tls-cert and --mqtt-tls-key go together (the client certificate and its key)");
  }
  for (const auto& [field, path] :
       {std::pair{"--mqtt-tls-ca", &o.tls_ca}, std::pair{"--mqtt-tls-cert", &o.tls_cert},
        std::pair{"--mqtt-tls-key", &o.tls_key}}) {
    if (path->empty()) continue;
    UWB_RETURN_IF_ERROR(Readable(field, *path));
  }
  if (!o.password.empty() && o.username.empty()) {
    return absl::InvalidArgumentError(
        "--mqtt-password-file needs --mqtt-username (MQTT sends a password only with a user)");
  }
  return absl::OkStatus();
}

}  // namespace uwb::mqtt
