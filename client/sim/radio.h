// Physics of simulated DW1000 radios: each device has its own free-running 40-bit clock
// (random origin, crystal offset) and antenna delays; SimulateExchange plays one three-message
// DS-TWR exchange in true time and returns the six timestamps each chip would report with its
// antenna-delay registers at 0. Pure given the Rng; not thread-safe (the Rng is not).
#pragma once

#include <functional>
#include <string>

#include "client/sim/rng.h"
#include "server/core/ds_twr.h"

namespace uwb::sim {

struct SimDevice {
  std::string id;
  bool is_anchor = true;
  double tx_delay_ticks = 0;  // true time from TX timestamp to the signal leaving the antenna
  double rx_delay_ticks = 0;  // true time from the antenna to the RX timestamp
  double ppm = 0;             // clock runs at (1 + ppm * 1e-6) x true time
  long double clock_origin_ticks = 0;  // counter reading at true time 0 (unwrapped)

  double total_delay_ticks() const { return tx_delay_ticks + rx_delay_ticks; }
  // The total delay as this device's own clock counts it: what its TX_ANT_DLY + RX_ANT_DLY
  // registers (applied in its own ticks) must hold, and what a perfect calibration recovers.
  double own_clock_delay_ticks() const { return (1.0 + ppm * 1e-6) * total_delay_ticks(); }
  // Unwrapped counter reading at true time t (ticks since the simulation started).
  long double Reading(long double t) const { return clock_origin_ticks + (1.0L + ppm * 1e-6L) * t; }
  // True time at which the unwrapped counter reads `reading`.
  long double TimeAt(long double reading) const {
    return (reading - clock_origin_ticks) / (1.0L + ppm * 1e-6L);
  }
};

struct ExchangeParams {
  double reply1_ticks = 0;          // responder's programmed reply (poll_rx -> resp_tx)
  double reply2_ticks = 0;          // initiator's programmed reply (resp_rx -> final_tx)
  double rx_noise_sigma_ticks = 0;  // Gaussian noise on every RX timestamp
  double excess_path_m = 0;         // NLOS: extra path length on every flight of this exchange
};

struct ExchangeResult {
  DsTwrTimestamps timestamps;
  long double end_ticks = 0;  // true time of the final's reception
};

// `distance_m(t)` gives the true A-B distance at true time t (ticks), for moving tags.
ExchangeResult SimulateExchange(const SimDevice& a, const SimDevice& b, long double start_ticks,
                                const std::function<double(long double)>& distance_m,
                                const ExchangeParams& params, Rng& rng);

}  // namespace uwb::sim
