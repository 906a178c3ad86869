#include "tests/soak/workload.h"

#include <chrono>

#include "absl/strings/str_cat.h"
#include "client/calibration_request.h"
#include "grpcpp/grpcpp.h"
#include "httplib.h"
#include "uwb/v1/calibration.grpc.pb.h"
#include "uwb/v1/fleet.grpc.pb.h"
#include "uwb/v1/positioning.grpc.pb.h"

namespace uwb::soak {
namespace {

using Clock = std::chrono::steady_clock;

// Sleeps in small steps; false once `stop` is set.
bool SleepUnlessStopped(const std::atomic<bool>& stop, std::chrono::milliseconds duration) {
  const auto until = Clock::now() + duration;
  while (!stop) {
    const auto now = Clock::now();
    if (now >= until) return true;
    std::this_thread::sleep_for(
        std::min<Clock::duration>(until - now, std::chrono::milliseconds(50)));
  }
  return false;
}

void SetDeadline(grpc::ClientContext& context, std::chrono::milliseconds timeout) {
  context.set_deadline(std::chrono::system_clock::now() + timeout);
}

template <typename Service>
std::unique_ptr<typename Service::Stub> NewStub(const client::Connection& connection) {
  return Service::NewStub(*client::MakeChannel(connection));
}

// A status as a histogram key: numbers (batch seqs, gateway numbers, ports) as N, at most 100
// characters, so that one cause is one line.
std::string Reason(const std::string& text) {
  std::string key;
  for (char c : text.substr(0, 160)) {
    const bool digit = c >= '0' && c <= '9';
    if (!digit) {
      key += c;
    } else if (key.empty() || key.back() != 'N') {
      key += 'N';
    }
  }
  return key.substr(0, 100);
}

}  // namespace

Gateway::Gateway(client::Connection connection, std::string id, std::vector<RangingSample> samples,
                 int64_t cycle_span_ns, double rate)
    : id_(std::move(id)), samples_(std::move(samples)), cycle_span_ns_(cycle_span_ns), rate_(rate) {
  client::GatewayOptions options;
  options.gateway_id = id_;
  options.batch_size = 100;
  options.linger = std::chrono::milliseconds(50);
  options.initial_backoff = std::chrono::milliseconds(100);
  options.max_backoff = std::chrono::milliseconds(1000);
  options.on_retry = [this](const client::RetryEvent& event) {
    ++retries_;
    const std::string text = event.status.ToString();
    if (text.find("full") != std::string::npos) ++disk_full_errors_;
    std::lock_guard lock(mu_);
    last_error_ = text;
    ++retry_reasons_[Reason(text)];
  };
  options.on_acked = [this](const std::vector<int64_t>& tags) {
    std::lock_guard lock(mu_);
    for (int64_t seq : tags) {
      if (seq <= 0 || static_cast<size_t>(seq) >= acked_.size()) {
        ++repeated_acks_;  // never sent: counted with the anomalies
        continue;
      }
      if (acked_[seq]) {
        ++repeated_acks_;
      } else {
        acked_[seq] = true;
        ++acked_count_;
        if (ack_latency_) {
          ack_latency_(
              std::chrono::duration<double, std::milli>(Clock::now() - added_at_[seq]).count());
        }
      }
    }
  };
  stream_ = std::make_unique<client::GatewayStream>(std::move(connection), options);
}

Gateway::~Gateway() {
  Stop();
  stream_.reset();
}

void Gateway::Start() {
  thread_ = std::thread([this] { Run(); });
}

void Gateway::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

absl::Status Gateway::Close() {
  Stop();
  return stream_->Close();
}

void Gateway::Run() {
  const auto start = Clock::now();
  for (int64_t n = 0; !stop_ && !samples_.empty(); ++n) {
    const auto due = start + std::chrono::nanoseconds(static_cast<int64_t>(n * 1e9 / rate_));
    if (Clock::now() < due) std::this_thread::sleep_until(due);
    const size_t cycle = n / samples_.size();
    RangingSample sample = samples_[n % samples_.size()];
    sample.gateway = id_;
    sample.seq = static_cast<uint64_t>(n + 1);
    if (sample.time_ns) *sample.time_ns += static_cast<int64_t>(cycle) * cycle_span_ns_;
    {
      std::lock_guard lock(mu_);
      acked_.push_back(false);  // before Add: the ack may come before Add returns
      added_at_.push_back(Clock::now());
    }
    const absl::Status added = stream_->Add(sample, n + 1);
    if (!added.ok()) {
      std::lock_guard lock(mu_);
      acked_.pop_back();
      added_at_.pop_back();
      last_error_ = absl::StrCat("Add failed for good: ", added.ToString());
      return;
    }
    ++sent_;
  }
}

int64_t Gateway::acked() const {
  std::lock_guard lock(mu_);
  return acked_count_;
}
int64_t Gateway::repeated_acks() const {
  std::lock_guard lock(mu_);
  return repeated_acks_;
}
std::string Gateway::last_error() const {
  std::lock_guard lock(mu_);
  return last_error_;
}
std::map<std::string, int64_t> Gateway::retry_reasons() const {
  std::lock_guard lock(mu_);
  return retry_reasons_;
}
std::vector<bool> Gateway::acked_seqs() const {
  std::lock_guard lock(mu_);
  return acked_;
}

GrpcPoller::GrpcPoller(client::Connection connection, Incarnation incarnation,
                       std::chrono::milliseconds period) {
  thread_ = std::thread([this, connection, incarnation, period] {
    auto stub = NewStub<v1::Positioning>(connection);
    do {
      grpc::ClientContext context;
      client::AttachToken(connection, context);
      SetDeadline(context, std::chrono::seconds(2));
      v1::ListLatestResponse response;
      const int serving = incarnation();
      if (stub->ListLatest(&context, {}, &response).ok()) {
        ++counters_.ok;
        counters_.last_ok_incarnation = serving;
      } else {
        ++counters_.failed;
      }
    } while (SleepUnlessStopped(stop_, period));
  });
}
GrpcPoller::~GrpcPoller() { Stop(); }
void GrpcPoller::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

HttpPoller::HttpPoller(int port, std::string token, Incarnation incarnation,
                       std::chrono::milliseconds period) {
  thread_ = std::thread([this, port, token, incarnation, period] {
    httplib::Client http("127.0.0.1", port);
    http.set_connection_timeout(2);
    http.set_read_timeout(2);
    const httplib::Headers headers = {{"Authorization", "Bearer " + token}};
    do {
      const int serving = incarnation();
      httplib::Result result = http.Get("/api/v1/positions", headers);
      if (result && result->status == 200 && !result->body.empty() && result->body[0] == '{') {
        ++counters_.ok;
        counters_.last_ok_incarnation = serving;
      } else {
        ++counters_.failed;
      }
    } while (SleepUnlessStopped(stop_, period));
  });
}
HttpPoller::~HttpPoller() { Stop(); }
void HttpPoller::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

Watcher::Watcher(client::Connection connection, Incarnation incarnation) {
  thread_ = std::thread([this, connection, incarnation] {
    auto stub = NewStub<v1::Positioning>(connection);
    do {
      grpc::ClientContext context;
      client::AttachToken(connection, context);
      {
        std::lock_guard lock(mu_);
        if (stop_) return;
        context_ = &context;
      }
      const int serving = incarnation();
      ++streams_;
      auto reader = stub->WatchPositions(&context, {});
      v1::TagPosition position;
      while (reader->Read(&position)) {
        ++counters_.ok;
        counters_.last_ok_incarnation = serving;
      }
      const grpc::Status ended = reader->Finish();
      {
        std::lock_guard lock(mu_);
        context_ = nullptr;
        ++end_reasons_[Reason(absl::StrCat(ended.error_code(), ": ", ended.error_message()))];
      }
      ++counters_.failed;
    } while (SleepUnlessStopped(stop_, std::chrono::milliseconds(200)));
  });
}
Watcher::~Watcher() { Stop(); }
std::map<std::string, int64_t> Watcher::end_reasons() const {
  std::lock_guard lock(mu_);
  return end_reasons_;
}
void Watcher::Stop() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
    if (context_ != nullptr) static_cast<grpc::ClientContext*>(context_)->TryCancel();
  }
  if (thread_.joinable()) thread_.join();
}

CalibrationDriver::CalibrationDriver(client::Connection connection, uint64_t seed) {
  thread_ = std::thread([this, connection, seed] { Run(connection, seed); });
}
CalibrationDriver::~CalibrationDriver() { Stop(); }
void CalibrationDriver::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}
std::vector<int64_t> CalibrationDriver::job_ids() const {
  std::lock_guard lock(mu_);
  return job_ids_;
}
std::map<std::string, int64_t> CalibrationDriver::start_failures() const {
  std::lock_guard lock(mu_);
  return start_failures_;
}
bool CalibrationDriver::Sleep(std::chrono::milliseconds duration) {
  return SleepUnlessStopped(stop_, duration);
}

void CalibrationDriver::Run(client::Connection connection, uint64_t seed) {
  std::mt19937_64 rng(seed);
  auto stub = NewStub<v1::Calibration>(connection);
  static const char* const kMethods[] = {"rough", "official", "best"};
  static const char* const kReferences[] = {"surveyed", "jig:5", "surveyed,jig:5"};
  std::chrono::milliseconds pause(std::uniform_int_distribution<int>(2000, 6000)(rng));
  while (Sleep(pause)) {
    pause = std::chrono::milliseconds(std::uniform_int_distribution<int>(2000, 6000)(rng));
    v1::StartCalibrationRequest request = *client::CalibrationRequestFromWords(
        kMethods[std::uniform_int_distribution<int>(0, 2)(rng)],
        kReferences[std::uniform_int_distribution<int>(0, 2)(rng)]);
    request.set_seed(rng() % 1000 + 1);
    const bool cancel = std::bernoulli_distribution(0.5)(rng);
    const int cancel_after_ms = std::uniform_int_distribution<int>(0, 2000)(rng);
    grpc::ClientContext context;
    client::AttachToken(connection, context);
    SetDeadline(context, std::chrono::seconds(3));
    v1::CalibrationJob job;
    if (const grpc::Status started = stub->StartCalibration(&context, request, &job);
        !started.ok()) {
      ++counters_.start_failed;
      {
        std::lock_guard lock(mu_);
        ++start_failures_[Reason(
            absl::StrCat(started.error_code(), ": ", started.error_message()))];
      }
      // The server is restarting or its disk is full: try again soon, not in seconds.
      pause = std::chrono::milliseconds(std::uniform_int_distribution<int>(250, 750)(rng));
      continue;
    }
    ++counters_.started;
    {
      std::lock_guard lock(mu_);
      job_ids_.push_back(job.job_id());
    }
    if (!cancel || !Sleep(std::chrono::milliseconds(cancel_after_ms))) continue;
    grpc::ClientContext cancel_context;
    client::AttachToken(connection, cancel_context);
    SetDeadline(cancel_context, std::chrono::seconds(3));
    v1::CancelJobRequest cancel_request;
    cancel_request.set_job_id(job.job_id());
    const grpc::Status cancelled = stub->CancelJob(&cancel_context, cancel_request, &job);
    if (cancelled.ok()) {
      ++counters_.cancelled;
    } else if (cancelled.error_code() == grpc::StatusCode::FAILED_PRECONDITION) {
      ++counters_.cancel_refused;  // it had finished (or the server marked it failed)
    } else {
      ++counters_.cancel_failed;
    }
  }
}

bool RegisterDevices(const client::Connection& operator_connection, const sim::Simulation& site,
                     std::string* error) {
  auto fleet = v1::Fleet::NewStub(*client::MakeChannel(operator_connection));
  for (const sim::TruthDevice& d : site.truth.devices) {
    v1::CreateDeviceRequest request;
    v1::Device& device = *request.mutable_device();
    device.set_id(d.id);
    device.set_role(d.is_anchor ? v1::DEVICE_ROLE_ANCHOR : v1::DEVICE_ROLE_TAG);
    device.set_delay_ticks(d.delay_ticks);
    if (d.position_m) {
      device.mutable_position()->set_x_m(d.position_m->x());
      device.mutable_position()->set_y_m(d.position_m->y());
      device.mutable_position()->set_z_m(d.position_m->z());
    }
    grpc::ClientContext context;
    client::AttachToken(operator_connection, context);
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::Device created;
    const grpc::Status status = fleet->CreateDevice(&context, request, &created);
    if (!status.ok()) {
      *error = absl::StrCat("CreateDevice ", d.id, ": ", status.error_message());
      return false;
    }
  }
  return true;
}

}  // namespace uwb::soak
