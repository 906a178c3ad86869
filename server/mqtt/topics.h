// MQTT topic names of one site: <prefix>/<site>/tags/<tag>/location, .../zones/<zone>/events,
// .../calibration/active, .../server/status, .../server/stats. Checks that names can be topic
// levels (no wildcard, no '/', no NUL) so a tag or zone id never publishes elsewhere. Pure.
#pragma once

#include <string>

#include "absl/status/status.h"

namespace uwb::mqtt {

// One topic level: 1-128 characters, none of '/', '+', '#' or NUL. `field` names the flag or
// field in the error (e.g. "--mqtt-site").
absl::Status ValidateTopicLevel(const std::string& field, const std::string& value);
// The prefix: one or more levels separated by '/', each valid as above ("uwb", "acme/rtls").
absl::Status ValidateTopicPrefix(const std::string& field, const std::string& value);

class Topics {
 public:
  // Both must have passed the checks above.
  Topics(std::string prefix, std::string site);

  const std::string& site() const { return site_; }
  std::string Location(const std::string& tag) const;  // retained
  std::string ZoneEvents(const std::string& zone) const;
  std::string CalibrationActive() const;  // retained
  std::string Status() const;             // retained "online", will "offline"
  std::string Stats() const;

 private:
  std::string root_;  // "<prefix>/<site>"
  std::string site_;
};

}  // namespace uwb::mqtt
