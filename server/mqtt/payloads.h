// MQTT payloads: the uwb.v1 messages of proto/uwb/v1/mqtt.proto built from the store's types,
// and their JSON (protobuf's mapping, proto field names, every field present). Pure.
#pragma once

#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "google/protobuf/message.h"
#include "storage/calibrations.h"
#include "storage/positions.h"
#include "uwb/v1/mqtt.pb.h"

namespace uwb::mqtt {

// 0-100 from what the fix's checks said and its accuracy radius (2DRMS, metres; 0 unknown):
// outside the site or unchecked 0; good 100 less one point per centimetre (1 at worst, 50 when
// the radius is unknown); suspect at most 50.
int QualityPercent(v1::FixQuality quality, double accuracy_radius_m);

v1::MqttTagLocation LocationMessage(const std::string& site, const PositionFix& fix);

// `active` nullopt: none active (job_id 0). `job` adds the method, verdict and devices when
// known.
v1::MqttActiveCalibration CalibrationMessage(
    const std::string& site, const std::optional<storage::ActiveCalibration>& active,
    const calibration::CalibrationJob* job, int devices);

}  // namespace uwb::mqtt
