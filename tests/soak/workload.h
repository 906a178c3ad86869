// The soak's clients, each on its own thread until Stop: gateways streaming simulated samples
// at a fixed rate through the client library, dashboards polling positions over gRPC and HTTP
// and watching them, and an operator starting and cancelling calibration jobs at random. Each
// counts what it did; `incarnation` tells which server process answered (for "worked again
// after the last restart"). Thread-safe.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "client/connection.h"
#include "client/gateway_stream.h"
#include "client/sim/scenario.h"
#include "server/core/ranging_sample.h"

namespace uwb::soak {

using Incarnation = std::function<int()>;

// Adds `samples` (one cycle, in time order) to a GatewayStream at `rate` per second, cycle
// after cycle with the times moved on by `cycle_span_ns`; every sample gets the next seq
// (1, 2, ...) and this gateway's id, so every one sent is distinct.
class Gateway {
 public:
  Gateway(client::Connection connection, std::string id, std::vector<RangingSample> samples,
          int64_t cycle_span_ns, double rate);
  ~Gateway();
  // Called (on the stream's thread) with each sample's time from Add to its acknowledgement,
  // milliseconds. Set before Start.
  void OnAckLatency(std::function<void(double ms)> sink) { ack_latency_ = std::move(sink); }
  void Start();
  // Stops adding; Close flushes what is buffered (waits for every ack).
  void Stop();
  absl::Status Close();

  const std::string& id() const { return id_; }
  int64_t sent() const { return sent_; }
  int64_t acked() const;  // distinct seqs acknowledged
  int64_t repeated_acks() const;
  int64_t retries() const { return retries_; }
  int64_t disk_full_errors() const { return disk_full_errors_; }  // retries naming a full disk
  std::string last_error() const;
  // Why streams ended, "CODE: message" with numbers as N, cut at 100 characters -> how often.
  std::map<std::string, int64_t> retry_reasons() const;
  client::IngestTotals totals() const { return stream_->totals(); }
  // Seqs 1..sent(): whether each was acknowledged (index = seq).
  std::vector<bool> acked_seqs() const;

 private:
  void Run();

  const std::string id_;
  const std::vector<RangingSample> samples_;
  const int64_t cycle_span_ns_;
  const double rate_;
  std::atomic<bool> stop_{false};
  std::atomic<int64_t> sent_{0}, retries_{0}, disk_full_errors_{0};
  mutable std::mutex mu_;
  std::vector<bool> acked_{false};                                   // index 0 unused
  std::vector<std::chrono::steady_clock::time_point> added_at_{{}};  // index = seq
  std::function<void(double ms)> ack_latency_;
  int64_t acked_count_ = 0, repeated_acks_ = 0;
  std::string last_error_;
  std::map<std::string, int64_t> retry_reasons_;
  // After what its callbacks use, so that it is destroyed (and its threads end) first.
  std::unique_ptr<client::GatewayStream> stream_;
  std::thread thread_;
};

// A dashboard: what it did and which server answered last.
struct DashboardCounters {
  std::atomic<int64_t> ok{0}, failed{0};
  std::atomic<int> last_ok_incarnation{0};
};

// Positioning.ListLatest every `period`.
class GrpcPoller {
 public:
  GrpcPoller(client::Connection connection, Incarnation incarnation,
             std::chrono::milliseconds period);
  ~GrpcPoller();
  void Stop();
  const DashboardCounters& counters() const { return counters_; }

 private:
  DashboardCounters counters_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// GET /api/v1/positions every `period`; ok means 200 with a JSON body.
class HttpPoller {
 public:
  HttpPoller(int port, std::string token, Incarnation incarnation,
             std::chrono::milliseconds period);
  ~HttpPoller();
  void Stop();
  const DashboardCounters& counters() const { return counters_; }

 private:
  DashboardCounters counters_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// Positioning.WatchPositions, opened again whenever it ends. `ok` counts positions received,
// `failed` the streams that ended; a stream that delivered after a restart sets
// last_ok_incarnation.
class Watcher {
 public:
  Watcher(client::Connection connection, Incarnation incarnation);
  ~Watcher();
  void Stop();
  const DashboardCounters& counters() const { return counters_; }
  int64_t streams() const { return streams_; }
  std::map<std::string, int64_t> end_reasons() const;

 private:
  DashboardCounters counters_;
  std::atomic<int64_t> streams_{0};
  std::atomic<bool> stop_{false};
  mutable std::mutex mu_;
  std::map<std::string, int64_t> end_reasons_;
  void* context_ = nullptr;  // the open stream's grpc::ClientContext, to cancel it
  std::thread thread_;
};

struct CalibrationCounters {
  std::atomic<int64_t> started{0}, start_failed{0}, cancelled{0}, cancel_refused{0},
      cancel_failed{0};
};

// Starts a job every 2–6 s (method and reference at random), and cancels about half of them
// 0–2 s later; a start the server refused (restarting, disk full) is tried again 0.25–0.75 s
// later, its reason counted. The ids of the jobs the server acknowledged are kept.
class CalibrationDriver {
 public:
  CalibrationDriver(client::Connection connection, uint64_t seed);
  ~CalibrationDriver();
  void Stop();
  const CalibrationCounters& counters() const { return counters_; }
  std::vector<int64_t> job_ids() const;
  // Why starts failed: the status with its numbers folded, and how often.
  std::map<std::string, int64_t> start_failures() const;

 private:
  void Run(client::Connection connection, uint64_t seed);
  bool Sleep(std::chrono::milliseconds duration);  // false once stopped

  CalibrationCounters counters_;
  std::atomic<bool> stop_{false};
  mutable std::mutex mu_;
  std::vector<int64_t> job_ids_;
  std::map<std::string, int64_t> start_failures_;
  std::thread thread_;
};

// Registers every device of `site` (anchors with their surveyed positions) over gRPC as the
// operator; false with `error` set at the first refusal.
bool RegisterDevices(const client::Connection& operator_connection, const sim::Simulation& site,
                     std::string* error);

}  // namespace uwb::soak
