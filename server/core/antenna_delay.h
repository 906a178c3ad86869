// The product's antenna-delay convention (README "Physics and conventions"): a device's delay
// is its TOTAL delay T_d = T_tx + T_rx in ticks; the DW1000 registers hold TX_ANT_DLY = RX_ANT_DLY
// = T_d / 2. A pair's exchange carries T_dAB = T_dA + T_dB. Pure functions; thread-safe.
#pragma once

#include <cstdint>

namespace uwb {

// DecaWave's default register value, used by the `rough` calibration.
inline constexpr uint16_t kDefaultAntennaDelayRegister = 16436;
inline constexpr double kDefaultTotalDelayTicks = 2.0 * kDefaultAntennaDelayRegister;

// The value to program into both TX_ANT_DLY and RX_ANT_DLY for a total delay, rounded to the
// nearest tick and clamped to the 16-bit register.
uint16_t AntennaDelayRegister(double total_delay_ticks);

constexpr double TotalDelayFromRegister(uint16_t register_value) { return 2.0 * register_value; }

}  // namespace uwb
