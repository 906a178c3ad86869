#include "server/core/antenna_delay.h"

#include <cmath>

namespace uwb {

uint16_t AntennaDelayRegister(double total_delay_ticks) {
  const double half = std::round(total_delay_ticks / 2.0);
  if (!(half > 0.0)) return 0;  // also catches NaN
  if (half > 65535.0) return 65535;
  return static_cast<uint16_t>(half);
}

}  // namespace uwb
