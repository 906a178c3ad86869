// The three-message DS-TWR exchange (poll, response, final) and its time-of-flight estimators.
// Initiator A stamps poll_tx, resp_rx, final_tx; responder B stamps poll_rx, resp_tx, final_rx.
// Estimators take the four intervals in ticks and return a time of flight in ticks. They are
// exact for replies up to 1 s (no int64 overflow: the products are formed from small
// differences, see ds_twr.cc). Pure functions; thread-safe.
#pragma once

#include <cstdint>

#include "absl/status/status.h"
#include "server/core/dw1000_time.h"

namespace uwb {

// Raw 40-bit chip timestamps of one exchange, antenna-delay registers at 0.
struct DsTwrTimestamps {
  uint64_t poll_tx = 0;   // A's clock
  uint64_t poll_rx = 0;   // B's clock
  uint64_t resp_tx = 0;   // B's clock
  uint64_t resp_rx = 0;   // A's clock
  uint64_t final_tx = 0;  // A's clock
  uint64_t final_rx = 0;  // B's clock
  friend bool operator==(const DsTwrTimestamps&, const DsTwrTimestamps&) = default;
};

// The four intervals, each measured on one device's clock, in ticks.
struct DsTwrIntervals {
  int64_t round1 = 0;  // resp_rx - poll_tx (A)
  int64_t reply1 = 0;  // resp_tx - poll_rx (B)
  int64_t round2 = 0;  // final_rx - resp_tx (B)
  int64_t reply2 = 0;  // final_tx - resp_rx (A)
  friend bool operator==(const DsTwrIntervals&, const DsTwrIntervals&) = default;
};

constexpr DsTwrIntervals ComputeIntervals(const DsTwrTimestamps& t) {
  return {IntervalTicks(t.poll_tx, t.resp_rx), IntervalTicks(t.poll_rx, t.resp_tx),
          IntervalTicks(t.resp_tx, t.final_rx), IntervalTicks(t.resp_rx, t.final_tx)};
}

// What an exchange must satisfy to be physically plausible.
struct IntervalLimits {
  // Longest accepted reply time (DW1000 firmware replies within milliseconds; 1 s is generous).
  int64_t max_reply_ticks = static_cast<int64_t>(kTicksPerSecond);
  // Shortest accepted reply time: the radio cannot turn around faster than this.
  int64_t min_reply_ticks = static_cast<int64_t>(10e-6 * kTicksPerSecond);
  // Largest round - reply excess: two flights at the maximum range plus two devices' delays
  // (uncalibrated, ~65.7 k ticks; allow 2x).
  double max_range_m = 1000.0;
  int64_t max_pair_delay_ticks = 131072;
  // Relative crystal offset tolerated between the two clocks, as parts per million. A round may
  // be shorter than its reply only by this much of the reply (the clocks run at different rates).
  double max_relative_drift_ppm = 100.0;
};

// OK, or INVALID_ARGUMENT naming the interval, its value and the accepted range.
absl::Status ValidateIntervals(const DsTwrIntervals& intervals, const IntervalLimits& limits = {});

// Asymmetric DS-TWR (Jiang & Leung): (R1*R2 - P1*P2) / (R1 + R2 + P1 + P2). Cancels crystal
// offsets to first order for any reply times. Includes half the pair's total antenna delay.
double AdsTofTicks(const DsTwrIntervals& i);

// Symmetric DS-TWR: (R1 - P1 + R2 - P2) / 4. Biased by crystal offsets when replies differ.
double SdsTofTicks(const DsTwrIntervals& i);

// Single-sided TWR on the first round trip: (R1 - P1) / 2. Biased by offset x reply time.
double SsTofTicks(const DsTwrIntervals& i);

// The paper's corrected eq. (9): ADS-TWR with the pair's total delay T_dAB removed,
//   (R1*R2 - P1*P2 - (P1 + P2)*T_dAB - T_dAB^2) / (R1 + R2 + P1 + P2 + 2*T_dAB).
// Under the delay model (R = P + T_dAB + 2*ToF) it equals AdsTofTicks(i) - T_dAB / 2.
double DelayCorrectedAdsTofTicks(const DsTwrIntervals& i, double pair_delay_ticks);

// --- Inline definitions (hot path: calibration evaluates these millions of times). ---
//
// With a = R1 - P1 and b = R2 - P2 computed exactly in integers, R1*R2 - P1*P2 =
// P1*b + P2*a + a*b. Each product has a small factor, so the double result has a relative error
// of ~1e-16 of |P|*|a| and the quotient is good to ~1e-10 ticks even for 1 s replies, where the
// direct products (~1e21) would overflow int64 and lose ~1e5 in double.

inline double AdsTofTicks(const DsTwrIntervals& i) {
  const double a = static_cast<double>(i.round1 - i.reply1);
  const double b = static_cast<double>(i.round2 - i.reply2);
  const double p1 = static_cast<double>(i.reply1);
  const double p2 = static_cast<double>(i.reply2);
  const double numerator = p1 * b + p2 * a + a * b;
  const double denominator = static_cast<double>(i.round1 + i.round2 + i.reply1 + i.reply2);
  return numerator / denominator;
}

inline double SdsTofTicks(const DsTwrIntervals& i) {
  return static_cast<double>((i.round1 - i.reply1) + (i.round2 - i.reply2)) / 4.0;
}

inline double SsTofTicks(const DsTwrIntervals& i) {
  return static_cast<double>(i.round1 - i.reply1) / 2.0;
}

inline double DelayCorrectedAdsTofTicks(const DsTwrIntervals& i, double pair_delay_ticks) {
  const double d = pair_delay_ticks;
  const double a = static_cast<double>(i.round1 - i.reply1);
  const double b = static_cast<double>(i.round2 - i.reply2);
  const double p1 = static_cast<double>(i.reply1);
  const double p2 = static_cast<double>(i.reply2);
  const double numerator = p1 * (b - d) + p2 * (a - d) + a * b - d * d;
  const double denominator =
      static_cast<double>(i.round1 + i.round2 + i.reply1 + i.reply2) + 2.0 * d;
  return numerator / denominator;
}

}  // namespace uwb
