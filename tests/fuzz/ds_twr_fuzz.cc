// The DS-TWR estimators on arbitrary 40-bit stamps: no undefined behaviour (UBSan), and for
// every exchange that ValidateIntervals accepts, finite estimates that obey the algebra: the
// ADS-TWR ToF lies between the two half round-trip excesses (it is a positive-weight average of
// a/2 and b/2, see ds_twr.h), and eq. (9) with no delay is ADS-TWR. Rejections name a field in
// valid UTF-8. Input: six 5-byte little-endian stamps, then an optional 4-byte pair delay.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

#include "server/core/ds_twr.h"
#include "server/core/printable.h"
#include "tests/fuzz/fuzz_check.h"

namespace {

uint64_t Stamp(const uint8_t* p) {
  uint64_t v = 0;
  for (int k = 4; k >= 0; --k) v = (v << 8) | p[k];
  return v;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 30) return 0;
  uwb::DsTwrTimestamps t;
  t.poll_tx = Stamp(data);
  t.poll_rx = Stamp(data + 5);
  t.resp_tx = Stamp(data + 10);
  t.resp_rx = Stamp(data + 15);
  t.final_tx = Stamp(data + 20);
  t.final_rx = Stamp(data + 25);
  const uwb::DsTwrIntervals i = uwb::ComputeIntervals(t);
  for (int64_t v : {i.round1, i.reply1, i.round2, i.reply2}) {
    FUZZ_CHECK(v >= 0 && v <= static_cast<int64_t>(uwb::kTimestampMask), "interval %lld",
               static_cast<long long>(v));
  }
  const absl::Status valid = uwb::ValidateIntervals(i);
  if (!valid.ok()) {
    FUZZ_CHECK(valid.code() == absl::StatusCode::kInvalidArgument, "code %d",
               static_cast<int>(valid.code()));
    FUZZ_CHECK(uwb::IsValidUtf8(std::string(valid.message())), "message not UTF-8");
    FUZZ_CHECK(std::string(valid.message()).find("round") != std::string::npos ||
                   std::string(valid.message()).find("reply") != std::string::npos,
               "message names no interval: %s", std::string(valid.message()).c_str());
    return 0;
  }
  const double ads = uwb::AdsTofTicks(i);
  const double sds = uwb::SdsTofTicks(i);
  const double ss = uwb::SsTofTicks(i);
  FUZZ_CHECK(std::isfinite(ads) && std::isfinite(sds) && std::isfinite(ss), "%g %g %g", ads, sds,
             ss);
  const double a = static_cast<double>(i.round1 - i.reply1) / 2;
  const double b = static_cast<double>(i.round2 - i.reply2) / 2;
  const double slack = 1e-9 * (std::abs(a) + std::abs(b)) + 1e-6;
  FUZZ_CHECK(ads >= std::min(a, b) - slack && ads <= std::max(a, b) + slack,
             "ADS %.6f outside [%.6f, %.6f]", ads, std::min(a, b), std::max(a, b));
  FUZZ_CHECK(std::abs(uwb::DelayCorrectedAdsTofTicks(i, 0) - ads) <= slack, "eq9(0) %.9f vs %.9f",
             uwb::DelayCorrectedAdsTofTicks(i, 0), ads);
  if (size >= 34) {
    int32_t raw;
    std::memcpy(&raw, data + 30, sizeof raw);
    // Any delay the limits allow, in ticks (a pair's total, up to max_pair_delay_ticks).
    const double delay = static_cast<double>(raw % 131072);
    const double corrected = uwb::DelayCorrectedAdsTofTicks(i, delay);
    FUZZ_CHECK(std::isfinite(corrected), "eq9(%g) = %g", delay, corrected);
  }
  return 0;
}
