#include "server/jobs/calibration_jobs.h"

#include <chrono>
#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/time.h"
#include "server/core/sample_validation.h"
#include "server/util/log.h"

namespace uwb::jobs {
namespace {

// A job's status or progress that could not be stored (a full disk, the store closing) is
// logged; the job goes on or ends as it would.
void LogIfNotStored(const absl::Status& status, int64_t job_id, const char* what) {
  if (status.ok()) return;
  Log(LogLevel::kWarning, "calibration.not_stored",
      {{"job", job_id}, {"what", what}, {"error", std::string(status.message())}});
}
template <typename T>
void LogIfNotStored(const absl::StatusOr<T>& result, int64_t job_id, const char* what) {
  LogIfNotStored(result.status(), job_id, what);
}

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

CalibrationJobs::CalibrationJobs(storage::Store& store, JobsOptions options)
    : store_(store), options_(options) {
  // A job that was queued or running when the last process stopped will never finish.
  if (auto jobs = store_.calibrations().ListJobs(); jobs.ok()) {
    for (const calibration::CalibrationJob& job : *jobs) {
      if (calibration::IsTerminal(job.status)) continue;
      LogIfNotStored(store_.calibrations().SetStatus(
                         job.id, calibration::JobStatus::kFailed,
                         calibration::JobError(absl::AbortedError(
                             "the server stopped before the job finished; start it again"))),
                     job.id, "failed after a restart");
    }
  }
  for (int k = 0; k < std::max(1, options_.workers); ++k) {
    workers_.emplace_back([this] { WorkLoop(); });
  }
}

CalibrationJobs::~CalibrationJobs() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
    for (auto& [id, flag] : cancel_flags_) flag->store(true);
    cv_.notify_all();
  }
  for (std::thread& t : workers_) t.join();
  for (const Pending& p : queue_) {
    LogIfNotStored(store_.calibrations().SetStatus(p.job_id, calibration::JobStatus::kCancelled),
                   p.job_id, "cancelled at shutdown");
  }
}

absl::StatusOr<calibration::Reference> CalibrationJobs::BuildReference(
    const CalibrationRequest& request) {
  calibration::DevicePositions positions;
  if (request.reference.surveyed) {
    absl::StatusOr<calibration::DevicePositions> registered = RegisteredPositions(store_);
    if (!registered.ok()) return registered.status();
    if (registered->size() < 2) {
      return absl::FailedPreconditionError(absl::StrCat(
          "reference 'surveyed' needs registered devices with positions; ", registered->size(),
          " have one. Register anchors with `uwbctl devices add ID --role anchor --position "
          "X,Y[,Z]`"));
    }
    positions = std::move(*registered);
  }
  return calibration::Reference::From(request.reference, positions);
}

absl::StatusOr<calibration::CalibrationJob> CalibrationJobs::Start(
    const CalibrationRequest& request, const std::string& parameters) {
  if (request.min_samples_per_pair < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("min_samples_per_pair = ", request.min_samples_per_pair,
                     " is not accepted; expected at least 1"));
  }
  if (request.selection.from_ns >= request.selection.to_ns) {
    return absl::InvalidArgumentError("the sample window is empty: from_ns must be below to_ns");
  }
  if (!request.selection.devices.empty()) {
    // Named at once: a typo in --devices would otherwise fail the job blaming another device.
    absl::StatusOr<std::vector<std::string>> known = store_.samples().DeviceKeyTable();
    if (!known.ok()) return known.status();
    const std::set<std::string> ids(known->begin(), known->end());
    for (const std::string& id : request.selection.devices) {
      if (!ids.count(id)) {
        return absl::NotFoundError(absl::StrCat(
            "devices: '", id,
            "' is not known to the server (no stored sample or registration names it); "
            "check the id with `uwbctl devices list`"));
      }
    }
  }
  absl::StatusOr<calibration::Reference> reference = BuildReference(request);
  if (!reference.ok()) return reference.status();
  absl::StatusOr<calibration::CalibrationJob> job =
      store_.calibrations().CreateJob(request.method, parameters);
  if (!job.ok()) return job.status();
  std::lock_guard lock(mu_);
  cancel_flags_[job->id] = std::make_shared<std::atomic<bool>>(false);
  queue_.push_back({job->id, request, std::move(*reference)});
  cv_.notify_one();
  Log(LogLevel::kInfo, "calibration.queued",
      {{"job", job->id},
       {"method", calibration::MethodName(job->method)},
       {"reference", calibration::DescribeSources(request.reference)},
       {"resolved", reference->Describe()}});
  return job;
}

absl::StatusOr<calibration::CalibrationJob> CalibrationJobs::Cancel(int64_t job_id) {
  bool flagged = false;
  {
    std::lock_guard lock(mu_);
    auto it = cancel_flags_.find(job_id);
    flagged = it != cancel_flags_.end();
    if (flagged) it->second->store(true);
    for (auto p = queue_.begin(); p != queue_.end(); ++p) {
      if (p->job_id != job_id) continue;
      queue_.erase(p);
      cancel_flags_.erase(job_id);
      return store_.calibrations().SetStatus(job_id, calibration::JobStatus::kCancelled);
    }
  }
  // Running (its flag is set: it stops at its next check), or finished. A job whose worker has
  // just stored its end still has a flag for a moment: what is stored decides.
  absl::StatusOr<calibration::CalibrationJob> job = store_.calibrations().GetJob(job_id);
  if (!job.ok()) return job.status();
  if (flagged && !calibration::IsTerminal(job->status)) return job;
  return absl::FailedPreconditionError(absl::StrCat(
      "job ", job_id, " already ", calibration::JobStatusName(job->status), "; nothing to cancel"));
}

void CalibrationJobs::WorkLoop() {
  while (true) {
    std::unique_lock lock(mu_);
    cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
    if (stopping_) return;
    Pending job = std::move(queue_.front());
    queue_.pop_front();
    lock.unlock();
    Run(job);
    lock.lock();
    cancel_flags_.erase(job.job_id);
  }
}

// What the engine would report vaguely (or about another device), said plainly before it runs:
// no data at all, a --devices id without samples, a threshold no pair reaches.
absl::Status CheckDataset(const calibration::CalibrationDataset& dataset,
                          const CalibrationRequest& request) {
  const SampleSelection& w = request.selection;
  const auto when = [](int64_t ns) {
    return absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", absl::FromUnixNanos(ns), absl::UTCTimeZone());
  };
  std::string window;
  if (w.from_ns > INT64_MIN) absl::StrAppend(&window, " from ", when(w.from_ns));
  if (w.to_ns < INT64_MAX) absl::StrAppend(&window, " before ", when(w.to_ns));
  if (dataset.samples() == 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("no usable samples stored", window,
                     dataset.unreferenced_samples() > 0
                         ? absl::StrCat(" for the reference (", dataset.unreferenced_samples(),
                                        " samples are of pairs it gives no distance for)")
                         : "",
                     "; ingest first (uwbctl ingest FILE.csv, or a gateway), or widen the window"));
  }
  std::set<int> seen;
  size_t most = 0;
  std::string most_pair;
  for (const calibration::PairData& p : dataset.pairs()) {
    if (p.samples.empty()) continue;
    seen.insert(p.initiator);
    seen.insert(p.responder);
    if (p.samples.size() > most) {
      most = p.samples.size();
      most_pair =
          absl::StrCat(dataset.device_ids()[p.initiator], "->", dataset.device_ids()[p.responder]);
    }
  }
  for (const std::string& id : w.devices) {
    const int index = dataset.FindDevice(id);
    if (index < 0 || !seen.count(index)) {
      return absl::FailedPreconditionError(
          absl::StrCat("device '", id, "' (in devices) has no usable samples", window,
                       "; check the id (uwbctl devices list) or ingest its exchanges first"));
    }
  }
  if (static_cast<int64_t>(most) < request.min_samples_per_pair) {
    return absl::FailedPreconditionError(
        absl::StrCat("no pair has min_samples_per_pair = ", request.min_samples_per_pair,
                     " usable samples (the most is ", most, ", pair ", most_pair,
                     "); lower --min-samples or ingest more"));
  }
  return absl::OkStatus();
}

void CalibrationJobs::Run(Pending& job) {
  std::shared_ptr<std::atomic<bool>> cancel;
  {
    std::lock_guard lock(mu_);
    cancel = cancel_flags_[job.job_id];
  }
  const auto started = std::chrono::steady_clock::now();
  if (auto running = store_.calibrations().SetStatus(job.job_id, calibration::JobStatus::kRunning);
      !running.ok()) {
    // Cancelled while queued (the job is final already: expected), or the store failed.
    if (running.status().code() == absl::StatusCode::kFailedPrecondition) {
      Log(LogLevel::kInfo, "calibration.not_run",
          {{"job", job.job_id}, {"reason", std::string(running.status().message())}});
    } else {
      LogIfNotStored(running, job.job_id, "running, so the job was not run");
    }
    return;
  }
  if (options_.on_running) options_.on_running(job.job_id);
  auto finish = [&](const absl::Status& status) {
    const bool cancelled = status.code() == absl::StatusCode::kCancelled;
    LogIfNotStored(store_.calibrations().SetStatus(job.job_id,
                                                   cancelled ? calibration::JobStatus::kCancelled
                                                             : calibration::JobStatus::kFailed,
                                                   cancelled ? "" : calibration::JobError(status)),
                   job.job_id, cancelled ? "cancelled" : "failed");
    Log(cancelled ? LogLevel::kInfo : LogLevel::kWarning, "calibration.ended",
        {{"job", job.job_id},
         {"status", cancelled ? "cancelled" : "failed"},
         {"error", std::string(status.message())}});
  };

  // Reading is the first 40% of the progress bar (its total is unknown until it ends).
  int64_t last_report_ns = 0;
  auto report = [&](double progress) {
    const int64_t now = NowNs();
    if (now - last_report_ns < 200'000'000) return;  // at most 5 writes per second
    last_report_ns = now;
    LogIfNotStored(store_.calibrations().SetProgress(job.job_id, progress), job.job_id, "progress");
  };
  absl::StatusOr<calibration::CalibrationDataset> dataset =
      LoadDataset(store_, job.reference, job.request.selection, cancel.get(),
                  [&](int64_t read) { report(0.4 * (1.0 - 1.0 / (1.0 + read / 1e6))); });
  if (!dataset.ok()) return finish(dataset.status());
  if (absl::Status s = CheckDataset(*dataset, job.request); !s.ok()) return finish(s);
  const auto loaded = std::chrono::steady_clock::now();

  calibration::CalibrationOptions options;
  options.min_samples_per_pair = job.request.min_samples_per_pair;
  options.devices = job.request.selection.devices;
  options.pso.seed = job.request.seed;
  options.threads = options_.engine_threads;
  options.cancel = cancel.get();
  options.progress = [&](const calibration::Progress& p) {
    if (p.total > 0) report(0.4 + 0.6 * static_cast<double>(p.done) / p.total);
  };
  absl::StatusOr<calibration::CalibrationResult> result =
      calibration::Calibrate(*dataset, job.request.method, options);
  if (!result.ok()) return finish(result.status());
  absl::StatusOr<calibration::CalibrationJob> done =
      store_.calibrations().Complete(job.job_id, *result);
  if (!done.ok()) return finish(done.status());
  const auto seconds = [](auto d) { return std::chrono::duration<double>(d).count(); };
  Log(LogLevel::kInfo, "calibration.succeeded",
      {{"job", job.job_id},
       {"method", calibration::MethodName(job.request.method)},
       {"samples", result->samples_used},
       {"devices", static_cast<int64_t>(result->devices.size())},
       {"excluded_pairs", static_cast<int64_t>(result->excluded_pairs.size())},
       {"verdict", calibration::VerdictName(result->verdict.level)},
       {"read_s", absl::StrCat(seconds(loaded - started))},
       {"solve_s", absl::StrCat(seconds(std::chrono::steady_clock::now() - loaded))}});
}

}  // namespace uwb::jobs
