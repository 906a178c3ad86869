// The MQTT payload builder and topic names: a fix from arbitrary bytes (any tag id, any doubles
// — NaN, infinities, huge — any quality text and excluded anchors) into its location message and
// JSON, and any site, tag or zone id into topic levels. Invariants: the quality percent is 0-100;
// the payload prints as valid UTF-8 JSON; a level the check accepts holds no '/', '+', '#' or NUL,
// and a topic built from accepted levels has exactly the levels it was built from.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

#include "proto/json.h"
#include "server/core/printable.h"
#include "server/mqtt/payloads.h"
#include "server/mqtt/topics.h"
#include "tests/fuzz/fuzz_check.h"

namespace {

// Reads from the input in order; zeros once it runs out.
class Bytes {
 public:
  Bytes(const uint8_t* data, size_t size) : data_(data), size_(size) {}
  double Double() {
    double v = 0;
    Take(&v, sizeof v);
    return v;
  }
  int64_t Int() {
    int64_t v = 0;
    Take(&v, sizeof v);
    return v;
  }
  std::string Text() {
    const size_t n = size_ > 0 ? std::min<size_t>(data_[0] % 48, size_ - 1) : 0;
    std::string out(reinterpret_cast<const char*>(data_ + (size_ > 0 ? 1 : 0)), n);
    const size_t used = std::min(size_, n + 1);
    data_ += used;
    size_ -= used;
    return out;
  }

 private:
  void Take(void* out, size_t n) {
    const size_t k = std::min(n, size_);
    std::memcpy(out, data_, k);
    data_ += k;
    size_ -= k;
  }
  const uint8_t* data_;
  size_t size_;
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Bytes in(data, size);
  uwb::PositionFix fix;
  fix.tag = in.Text();
  fix.time_ns = in.Int();
  fix.x_m = in.Double();
  fix.y_m = in.Double();
  fix.z_m = in.Double();
  fix.anchors_used = static_cast<int32_t>(in.Int());
  fix.residual_rms_m = in.Double();
  fix.dop = in.Double();
  fix.quality = in.Text();
  fix.excluded_anchors = {in.Text(), in.Text()};
  fix.quality_reasons = in.Text();
  fix.horizontal_sigma_m = in.Double();
  fix.vertical_sigma_m = in.Double();
  const std::string site = in.Text();
  const uwb::v1::MqttTagLocation location = uwb::mqtt::LocationMessage(site, fix);
  for (const auto quality : {uwb::v1::FIX_QUALITY_GOOD, uwb::v1::FIX_QUALITY_SUSPECT,
                             uwb::v1::FIX_QUALITY_OUTSIDE_SITE, uwb::v1::FIX_QUALITY_UNSPECIFIED}) {
    const int percent = uwb::mqtt::QualityPercent(quality, fix.horizontal_sigma_m);
    FUZZ_CHECK(percent >= 0 && percent <= 100, "quality percent %d", percent);
  }
  absl::StatusOr<std::string> json = uwb::proto_json::Print(location);
  FUZZ_CHECK(json.ok(), "payload does not print: %s", std::string(json.status().message()).c_str());
  FUZZ_CHECK(uwb::IsValidUtf8(*json), "payload not UTF-8");

  const std::string prefix = in.Text(), tag = in.Text();
  const bool site_ok = uwb::mqtt::ValidateTopicLevel("--mqtt-site", site).ok();
  const bool tag_ok = uwb::mqtt::ValidateTopicLevel("tag", tag).ok();
  const bool prefix_ok = uwb::mqtt::ValidateTopicPrefix("--mqtt-topic-prefix", prefix).ok();
  for (const auto& [ok, level] : {std::pair{site_ok, &site}, std::pair{tag_ok, &tag}}) {
    if (!ok) continue;
    FUZZ_CHECK(
        level->find_first_of("/+#") == std::string::npos && level->find('\0') == std::string::npos,
        "a level with a separator or wildcard accepted");
  }
  if (site_ok && tag_ok && prefix_ok) {
    const uwb::mqtt::Topics topics(prefix, site);
    const std::string topic = topics.Location(tag);
    FUZZ_CHECK(topic == prefix + "/" + site + "/tags/" + tag + "/location", "topic %s",
               topic.c_str());
  }
  return 0;
}
