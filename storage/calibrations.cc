#include "storage/calibrations.h"

#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "server/core/dw1000_time.h"
#include "server/core/status_macros.h"
#include "storage/internal/context.h"

namespace uwb::storage {
namespace {

using internal::Connection;
using internal::Statement;
using internal::WriteContext;

std::vector<std::string> SplitReasons(const std::string& text) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start < text.size()) {
    const size_t end = std::min(text.find('\n', start), text.size());
    out.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return out;
}

absl::StatusOr<calibration::CalibrationJob> ReadJob(Connection& db, int64_t job_id) {
  UWB_ASSIGN_OR_RETURN(
      Statement * stmt,
      db.Prepare(
          "SELECT id, method, parameters, status, progress, error, created_ns, "
          "started_ns, finished_ns, verdict, verdict_reasons FROM calibration_jobs WHERE id = ?1"));
  stmt->Bind(1, job_id);
  UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read calibration job"));
  if (!row) return absl::NotFoundError(absl::StrCat("calibration job ", job_id, " does not exist"));
  calibration::CalibrationJob job;
  job.id = stmt->Int(0);
  UWB_ASSIGN_OR_RETURN(job.method, calibration::ParseMethod(stmt->Text(1)));
  job.parameters = stmt->Text(2);
  UWB_ASSIGN_OR_RETURN(job.status, calibration::ParseJobStatus(stmt->Text(3)));
  job.progress = stmt->Double(4);
  job.error = stmt->Text(5);
  job.created_ns = stmt->Int(6);
  job.started_ns = stmt->OptionalInt(7);
  job.finished_ns = stmt->OptionalInt(8);
  if (const std::string verdict = stmt->Text(9); !verdict.empty()) {
    UWB_ASSIGN_OR_RETURN(job.verdict.level, calibration::ParseVerdictLevel(verdict));
  }
  job.verdict.reasons = SplitReasons(stmt->Text(10));
  stmt->Reset();
  return job;
}

bool TransitionAllowed(calibration::JobStatus from, calibration::JobStatus to) {
  if (from == calibration::JobStatus::kQueued) {
    return to == calibration::JobStatus::kRunning || to == calibration::JobStatus::kFailed ||
           to == calibration::JobStatus::kCancelled;
  }
  if (from == calibration::JobStatus::kRunning)
    return to == calibration::JobStatus::kFailed || to == calibration::JobStatus::kCancelled;
  return false;
}

absl::Status ValidateResult(int64_t job_id, const calibration::CalibrationResult& r) {
  auto bad = [&](const std::string& what) {
    return absl::InvalidArgumentError(
        absl::StrCat("calibration result of job ", job_id, ": ", what));
  };
  for (const calibration::DeviceDelay& d : r.devices) {
    if (d.id.empty()) return bad("delay device = '' is not accepted; expected a device id");
    if (!std::isfinite(d.delay_ticks) || std::isinf(d.stderr_ticks) || d.stderr_ticks < 0) {
      return bad(absl::StrCat("device '", d.id, "' delay_ticks = ", d.delay_ticks,
                              ", stderr_ticks = ", d.stderr_ticks,
                              " are not accepted; expected a finite delay and a std error >= 0 "
                              "(NaN: the method has none)"));
    }
  }
  for (const std::string& reason : r.verdict.reasons) {
    if (reason.empty() || reason.find('\n') != std::string::npos) {
      return bad("a verdict reason must be one non-empty line");
    }
  }
  for (const calibration::PairReport& p : r.pairs) {
    if (p.initiator.empty() || p.responder.empty()) {
      return bad("pair with an empty device id is not accepted");
    }
    // The robust statistics may be NaN (not computed); the rest is always known.
    for (double v : {p.reference_m, p.mean_error_before_m, p.mean_error_after_m, p.std_after_m}) {
      if (!std::isfinite(v)) {
        return bad(absl::StrCat("pair ", p.initiator, "->", p.responder, " has a value ", v,
                                "; expected finite distances and errors"));
      }
    }
    if (p.samples < 0) {
      return bad(absl::StrCat("pair ", p.initiator, "->", p.responder, " samples = ", p.samples,
                              " is not accepted; expected >= 0"));
    }
  }
  for (const calibration::ExcludedPair& p : r.excluded_pairs) {
    if (p.initiator.empty() || p.responder.empty() || p.reason.empty()) {
      return bad("an excluded pair needs both device ids and a reason");
    }
  }
  for (int64_t count :
       {r.samples_used, r.invalid_samples, r.unreferenced_samples, int64_t{r.iterations}}) {
    if (count < 0) {
      return bad(absl::StrCat("a sample or iteration count of ", count,
                              " is not accepted; expected >= 0"));
    }
  }
  if (!std::isfinite(r.speed_of_light_mps) || r.speed_of_light_mps < 0) {
    return bad(absl::StrCat("speed_of_light_mps = ", r.speed_of_light_mps,
                            " is not accepted; expected a finite speed >= 0 (0: unknown)"));
  }
  return absl::OkStatus();
}

double OptionalNumber(const Statement& row, int column) {
  return row.IsNull(column) ? std::numeric_limits<double>::quiet_NaN() : row.Double(column);
}

}  // namespace

absl::StatusOr<calibration::CalibrationJob> CalibrationStore::CreateJob(
    calibration::Method method, const std::string& parameters) {
  calibration::CalibrationJob job;
  UWB_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    UWB_ASSIGN_OR_RETURN(
        Statement * stmt,
        w.db.Prepare("INSERT INTO calibration_jobs (method, parameters, status, created_ns) "
                     "VALUES (?1, ?2, 'queued', ?3)"));
    stmt->Bind(1, calibration::MethodName(method));
    stmt->Bind(2, parameters);
    stmt->Bind(3, w.now_ns);
    UWB_RETURN_IF_ERROR(stmt->Run("create calibration job"));
    UWB_ASSIGN_OR_RETURN(job, ReadJob(w.db, sqlite3_last_insert_rowid(w.db.get())));
    return absl::OkStatus();
  }));
  JobChanged();
  return job;
}

absl::StatusOr<calibration::CalibrationJob> CalibrationStore::SetStatus(
    int64_t job_id, calibration::JobStatus status, const std::string& error) {
  if (status == calibration::JobStatus::kFailed && error.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("job ", job_id, ": status failed needs an error message"));
  }
  calibration::CalibrationJob job;
  UWB_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    UWB_ASSIGN_OR_RETURN(calibration::CalibrationJob current, ReadJob(w.db, job_id));
    if (!TransitionAllowed(current.status, status)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "calibration job ", job_id, " cannot go from ",
          calibration::JobStatusName(current.status), " to ", calibration::JobStatusName(status),
          status == calibration::JobStatus::kSucceeded
              ? " (a job succeeds through Complete with its result)"
              : ""));
    }
    UWB_ASSIGN_OR_RETURN(
        Statement * stmt,
        w.db.Prepare("UPDATE calibration_jobs SET status = ?2, error = ?3, "
                     "started_ns = coalesce(started_ns, ?4), finished_ns = ?5 WHERE id = ?1"));
    stmt->Bind(1, job_id);
    stmt->Bind(2, calibration::JobStatusName(status));
    stmt->Bind(3, error);
    stmt->Bind(4, status == calibration::JobStatus::kRunning ? std::optional<int64_t>(w.now_ns)
                                                             : std::nullopt);
    stmt->Bind(5,
               calibration::IsTerminal(status) ? std::optional<int64_t>(w.now_ns) : std::nullopt);
    UWB_RETURN_IF_ERROR(stmt->Run("update calibration job"));
    UWB_ASSIGN_OR_RETURN(job, ReadJob(w.db, job_id));
    return absl::OkStatus();
  }));
  JobChanged();
  return job;
}

absl::Status CalibrationStore::SetProgress(int64_t job_id, double progress) {
  if (!(progress >= 0 && progress <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("job ", job_id, ": progress = ", progress,
                                                   " is not accepted; expected [0, 1]"));
  }
  UWB_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    UWB_ASSIGN_OR_RETURN(calibration::CalibrationJob current, ReadJob(w.db, job_id));
    if (current.status != calibration::JobStatus::kRunning) {
      return absl::FailedPreconditionError(absl::StrCat("calibration job ", job_id, " is ",
                                                        calibration::JobStatusName(current.status),
                                                        "; only a running job reports progress"));
    }
    UWB_ASSIGN_OR_RETURN(Statement * stmt,
                         w.db.Prepare("UPDATE calibration_jobs SET progress = ?2 WHERE id = ?1"));
    stmt->Bind(1, job_id);
    stmt->Bind(2, progress);
    return stmt->Run("update job progress");
  }));
  JobChanged();
  return absl::OkStatus();
}

absl::StatusOr<calibration::CalibrationJob> CalibrationStore::Complete(
    int64_t job_id, const calibration::CalibrationResult& result) {
  UWB_RETURN_IF_ERROR(ValidateResult(job_id, result));
  calibration::CalibrationJob job;
  UWB_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    UWB_ASSIGN_OR_RETURN(calibration::CalibrationJob current, ReadJob(w.db, job_id));
    if (current.status != calibration::JobStatus::kRunning) {
      return absl::FailedPreconditionError(absl::StrCat("calibration job ", job_id, " is ",
                                                        calibration::JobStatusName(current.status),
                                                        "; only a running job can complete"));
    }
    UWB_ASSIGN_OR_RETURN(
        Statement * delay,
        w.db.Prepare("INSERT INTO calibration_delays (job_id, device, delay_ticks, "
                     "std_error_ticks) VALUES (?1, ?2, ?3, ?4)"));
    for (const calibration::DeviceDelay& d : result.devices) {
      delay->Bind(1, job_id);
      delay->Bind(2, d.id);
      delay->Bind(3, d.delay_ticks);
      delay->Bind(4, d.stderr_ticks);  // NaN binds as NULL
      UWB_RETURN_IF_ERROR(delay->Run("store delay of '" + d.id + "'"));
    }
    UWB_ASSIGN_OR_RETURN(
        Statement * pair,
        w.db.Prepare("INSERT INTO calibration_pairs (job_id, initiator, responder, "
                     "reference_distance_m, samples, mean_error_before_m, mean_error_after_m, "
                     "std_m, median_error_after_m, robust_std_after_m) "
                     "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)"));
    for (const calibration::PairReport& p : result.pairs) {
      pair->Bind(1, job_id);
      pair->Bind(2, p.initiator);
      pair->Bind(3, p.responder);
      pair->Bind(4, p.reference_m);
      pair->Bind(5, p.samples);
      pair->Bind(6, p.mean_error_before_m);
      pair->Bind(7, p.mean_error_after_m);
      pair->Bind(8, p.std_after_m);
      pair->Bind(9, p.median_error_after_m);
      pair->Bind(10, p.robust_std_after_m);
      UWB_RETURN_IF_ERROR(pair->Run("store residual of " + p.initiator + "->" + p.responder));
    }
    UWB_ASSIGN_OR_RETURN(
        Statement * excluded,
        w.db.Prepare("INSERT INTO calibration_excluded_pairs (job_id, initiator, responder, "
                     "samples, reason) VALUES (?1, ?2, ?3, ?4, ?5)"));
    for (const calibration::ExcludedPair& p : result.excluded_pairs) {
      excluded->Bind(1, job_id);
      excluded->Bind(2, p.initiator);
      excluded->Bind(3, p.responder);
      excluded->Bind(4, p.samples);
      excluded->Bind(5, p.reason);
      UWB_RETURN_IF_ERROR(excluded->Run("store excluded pair " + p.initiator + "->" + p.responder));
    }
    UWB_ASSIGN_OR_RETURN(
        Statement * done,
        w.db.Prepare("UPDATE calibration_jobs SET status = 'succeeded', progress = 1, "
                     "error = '', finished_ns = ?2, verdict = ?3, verdict_reasons = ?4, "
                     "samples_used = ?5, invalid_samples = ?6, unreferenced_samples = ?7, "
                     "iterations = ?8, speed_of_light_mps = ?9 WHERE id = ?1"));
    std::string reasons;
    for (const std::string& r : result.verdict.reasons) {
      absl::StrAppend(&reasons, reasons.empty() ? "" : "\n", r);
    }
    done->Bind(1, job_id);
    done->Bind(2, w.now_ns);
    done->Bind(3, result.verdict.level == calibration::VerdictLevel::kNotAssessed
                      ? std::string()
                      : calibration::VerdictName(result.verdict.level));
    done->Bind(4, reasons);
    done->Bind(5, result.samples_used);
    done->Bind(6, result.invalid_samples);
    done->Bind(7, result.unreferenced_samples);
    done->Bind(8, int64_t{result.iterations});
    done->Bind(9, result.speed_of_light_mps);
    UWB_RETURN_IF_ERROR(done->Run("complete calibration job"));
    UWB_ASSIGN_OR_RETURN(job, ReadJob(w.db, job_id));
    return absl::OkStatus();
  }));
  JobChanged();
  return job;
}

uint64_t CalibrationStore::job_changes() const {
  std::lock_guard lock(change_mu_);
  return job_changes_;
}

uint64_t CalibrationStore::WaitForJobChange(uint64_t seen,
                                            std::chrono::milliseconds timeout) const {
  std::unique_lock lock(change_mu_);
  change_cv_.wait_for(lock, timeout, [&] { return job_changes_ != seen; });
  return job_changes_;
}

void CalibrationStore::JobChanged() {
  {
    std::lock_guard lock(change_mu_);
    ++job_changes_;
  }
  change_cv_.notify_all();
}

absl::StatusOr<calibration::CalibrationJob> CalibrationStore::GetJob(int64_t job_id) {
  return internal::WithReadSnapshot(*context_->readers,
                                    [&](Connection& db) { return ReadJob(db, job_id); });
}

absl::StatusOr<std::vector<calibration::CalibrationJob>> CalibrationStore::ListJobs(
    int limit, int64_t before_id) {
  return internal::WithReadSnapshot(
      *context_->readers,
      [&](Connection& db) -> absl::StatusOr<std::vector<calibration::CalibrationJob>> {
        UWB_ASSIGN_OR_RETURN(
            Statement * ids,
            db.Prepare("SELECT id FROM calibration_jobs WHERE id < ?2 ORDER BY id DESC LIMIT ?1"));
        ids->Bind(1, int64_t{limit > 0 ? limit : -1});
        ids->Bind(2, before_id);
        std::vector<int64_t> job_ids;
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, ids->Step("list calibration jobs"));
          if (!row) break;
          job_ids.push_back(ids->Int(0));
        }
        std::vector<calibration::CalibrationJob> jobs;
        for (int64_t id : job_ids) {
          UWB_ASSIGN_OR_RETURN(calibration::CalibrationJob job, ReadJob(db, id));
          jobs.push_back(std::move(job));
        }
        return jobs;
      });
}

absl::StatusOr<calibration::CalibrationResult> CalibrationStore::GetResult(int64_t job_id) {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<calibration::CalibrationResult> {
        UWB_ASSIGN_OR_RETURN(calibration::CalibrationJob job, ReadJob(db, job_id));
        if (job.status != calibration::JobStatus::kSucceeded) {
          return absl::NotFoundError(absl::StrCat("calibration job ", job_id, " has no result (",
                                                  calibration::JobStatusName(job.status), ")"));
        }
        calibration::CalibrationResult result;
        result.method = job.method;
        result.verdict = job.verdict;
        UWB_ASSIGN_OR_RETURN(
            Statement * counts,
            db.Prepare("SELECT samples_used, invalid_samples, unreferenced_samples, iterations, "
                       "speed_of_light_mps FROM calibration_jobs WHERE id = ?1"));
        counts->Bind(1, job_id);
        UWB_ASSIGN_OR_RETURN(bool found, counts->Step("read calibration counts"));
        if (found) {
          result.samples_used = counts->Int(0);
          result.invalid_samples = counts->Int(1);
          result.unreferenced_samples = counts->Int(2);
          result.iterations = static_cast<int>(counts->Int(3));
          result.speed_of_light_mps = counts->Double(4);
        }
        counts->Reset();
        UWB_ASSIGN_OR_RETURN(
            Statement * delays,
            db.Prepare("SELECT device, delay_ticks, std_error_ticks FROM calibration_delays "
                       "WHERE job_id = ?1 ORDER BY device"));
        delays->Bind(1, job_id);
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, delays->Step("read calibration delays"));
          if (!row) break;
          const double ticks = delays->Double(1);
          result.devices.push_back(
              {delays->Text(0), ticks, TicksToSeconds(ticks) * 1e9, OptionalNumber(*delays, 2)});
        }
        UWB_ASSIGN_OR_RETURN(
            Statement * pairs,
            db.Prepare("SELECT initiator, responder, reference_distance_m, samples, "
                       "mean_error_before_m, mean_error_after_m, std_m, median_error_after_m, "
                       "robust_std_after_m FROM calibration_pairs WHERE job_id = ?1 "
                       "ORDER BY initiator, responder"));
        pairs->Bind(1, job_id);
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, pairs->Step("read calibration residuals"));
          if (!row) break;
          result.pairs.push_back({pairs->Text(0), pairs->Text(1), pairs->Double(2), pairs->Int(3),
                                  pairs->Double(4), pairs->Double(5), pairs->Double(6),
                                  OptionalNumber(*pairs, 7), OptionalNumber(*pairs, 8)});
        }
        UWB_ASSIGN_OR_RETURN(
            Statement * excluded,
            db.Prepare("SELECT initiator, responder, samples, reason FROM "
                       "calibration_excluded_pairs WHERE job_id = ?1 ORDER BY initiator, "
                       "responder"));
        excluded->Bind(1, job_id);
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, excluded->Step("read excluded pairs"));
          if (!row) break;
          result.excluded_pairs.push_back(
              {excluded->Text(0), excluded->Text(1), excluded->Int(2), excluded->Text(3)});
        }
        return result;
      });
}

absl::Status CalibrationStore::SetActive(int64_t job_id) {
  UWB_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    UWB_ASSIGN_OR_RETURN(calibration::CalibrationJob job, ReadJob(w.db, job_id));
    if (job.status != calibration::JobStatus::kSucceeded) {
      return absl::FailedPreconditionError(absl::StrCat("calibration job ", job_id, " is ",
                                                        calibration::JobStatusName(job.status),
                                                        "; only a succeeded job can be active"));
    }
    UWB_ASSIGN_OR_RETURN(
        Statement * stmt,
        w.db.Prepare("INSERT INTO active_calibration (singleton, job_id, activated_ns) "
                     "VALUES (1, ?1, ?2) ON CONFLICT (singleton) DO UPDATE SET "
                     "job_id = excluded.job_id, activated_ns = excluded.activated_ns"));
    stmt->Bind(1, job_id);
    stmt->Bind(2, w.now_ns);
    return stmt->Run("activate calibration");
  }));
  JobChanged();  // its `active` changed, and the one it replaced
  return absl::OkStatus();
}

absl::StatusOr<std::optional<ActiveCalibration>> CalibrationStore::GetActive() {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<std::optional<ActiveCalibration>> {
        UWB_ASSIGN_OR_RETURN(Statement * stmt,
                             db.Prepare("SELECT job_id, activated_ns FROM active_calibration"));
        UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read active calibration"));
        if (!row) return std::optional<ActiveCalibration>();
        ActiveCalibration active{stmt->Int(0), stmt->Int(1)};
        stmt->Reset();
        return std::optional<ActiveCalibration>(active);
      });
}

}  // namespace uwb::storage
