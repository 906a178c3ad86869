#include "client/sim/radio.h"

#include <cmath>

#include "server/core/dw1000_time.h"

namespace uwb::sim {
namespace {

// An RX timestamp: the counter reading at the (noisy) detection instant, to the nearest tick.
// Rounding rather than truncating keeps the quantisation unbiased; a constant offset would be
// indistinguishable from antenna delay and only shift what "true delay" means.
long double RxReading(long double exact_reading) { return std::floor(exact_reading + 0.5L); }

// The 40-bit register value of an integral unwrapped reading.
uint64_t Stamp(long double unwrapped_reading) {
  return static_cast<uint64_t>(
      std::fmod(unwrapped_reading, static_cast<long double>(kTimestampModulus)));
}

}  // namespace

ExchangeResult SimulateExchange(const SimDevice& a, const SimDevice& b, long double start_ticks,
                                const std::function<double(long double)>& distance_m,
                                const ExchangeParams& params, Rng& rng) {
  auto flight = [&](long double t) -> long double {
    return MetersToTicks(distance_m(t) + params.excess_path_m);
  };
  auto rx_noise = [&] { return params.rx_noise_sigma_ticks * rng.Normal(); };

  // Poll: A transmits at a whole tick of its own counter.
  const long double poll_tx_reading = std::floor(a.Reading(start_ticks));
  const long double poll_tx_t = a.TimeAt(poll_tx_reading);
  const long double poll_arrival_t = poll_tx_t + a.tx_delay_ticks + flight(poll_tx_t);
  const long double poll_rx_reading =
      RxReading(b.Reading(poll_arrival_t + b.rx_delay_ticks) + rx_noise());

  // Response: B transmits reply1 ticks (of its clock) after it stamped the poll.
  const long double resp_tx_reading = poll_rx_reading + std::floor(params.reply1_ticks);
  const long double resp_tx_t = b.TimeAt(resp_tx_reading);
  const long double resp_arrival_t = resp_tx_t + b.tx_delay_ticks + flight(resp_tx_t);
  const long double resp_rx_reading =
      RxReading(a.Reading(resp_arrival_t + a.rx_delay_ticks) + rx_noise());

  // Final: A transmits reply2 ticks (of its clock) after it stamped the response.
  const long double final_tx_reading = resp_rx_reading + std::floor(params.reply2_ticks);
  const long double final_tx_t = a.TimeAt(final_tx_reading);
  const long double final_arrival_t = final_tx_t + a.tx_delay_ticks + flight(final_tx_t);
  const long double final_rx_t = final_arrival_t + b.rx_delay_ticks;
  const long double final_rx_reading = RxReading(b.Reading(final_rx_t) + rx_noise());

  ExchangeResult result;
  result.timestamps = {Stamp(poll_tx_reading), Stamp(poll_rx_reading),  Stamp(resp_tx_reading),
                       Stamp(resp_rx_reading), Stamp(final_tx_reading), Stamp(final_rx_reading)};
  result.end_ticks = final_rx_t;
  return result;
}

}  // namespace uwb::sim
