#include "client/sim/live_gateway.h"

#include <chrono>
#include <thread>

#include "server/core/status_macros.h"

namespace uwb::sim {

absl::Status StreamLive(const std::vector<RangingSample>& samples,
                        const client::Connection& connection, client::GatewayOptions options,
                        double samples_per_second, LiveGatewayReport& report) {
  const std::string gateway = options.gateway_id;
  client::GatewayStream stream(connection, std::move(options));
  const auto start = std::chrono::steady_clock::now();
  // A real gateway keeps counting across restarts; start from the wall clock in microseconds so
  // that two runs of the same simulation are two sets of samples, not duplicates.
  const uint64_t seq_base =
      static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(
                                std::chrono::system_clock::now().time_since_epoch())
                                .count());
  for (size_t k = 0; k < samples.size(); ++k) {
    if (samples_per_second > 0) {
      std::this_thread::sleep_until(start +
                                    std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                        std::chrono::duration<double>(k / samples_per_second)));
    }
    RangingSample s = samples[k];
    s.gateway = gateway;
    s.seq = seq_base + k;
    s.time_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                    std::chrono::system_clock::now().time_since_epoch())
                    .count();
    UWB_RETURN_IF_ERROR(stream.Add(s, static_cast<int64_t>(k)));
  }
  absl::Status closed = stream.Close();
  report.totals = stream.totals();
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return closed;
}

}  // namespace uwb::sim
