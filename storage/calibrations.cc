#include "storage/calibrations.h"

#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "storage/internal/context.h"
#include "storage/internal/status_macros.h"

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

absl::StatusOr<CalibrationJob> ReadJob(Connection& db, int64_t job_id) {
  STORAGE_ASSIGN_OR_RETURN(
      Statement * stmt,
      db.Prepare(
          "SELECT id, method, parameters, status, progress, error, created_ns, "
          "started_ns, finished_ns, verdict, verdict_reasons FROM calibration_jobs WHERE id = ?1"));
  stmt->Bind(1, job_id);
  STORAGE_ASSIGN_OR_RETURN(bool row, stmt->Step("read calibration job"));
  if (!row) return absl::NotFoundError(absl::StrCat("calibration job ", job_id, " does not exist"));
  CalibrationJob job;
  job.id = stmt->Int(0);
  job.method = stmt->Text(1);
  job.parameters = stmt->Text(2);
  STORAGE_ASSIGN_OR_RETURN(job.status, ParseJobStatus(stmt->Text(3)));
  job.progress = stmt->Double(4);
  job.error = stmt->Text(5);
  job.created_ns = stmt->Int(6);
  job.started_ns = stmt->OptionalInt(7);
  job.finished_ns = stmt->OptionalInt(8);
  job.verdict = stmt->Text(9);
  job.verdict_reasons = SplitReasons(stmt->Text(10));
  stmt->Reset();
  return job;
}

bool TransitionAllowed(JobStatus from, JobStatus to) {
  if (from == JobStatus::kQueued) {
    return to == JobStatus::kRunning || to == JobStatus::kFailed || to == JobStatus::kCancelled;
  }
  if (from == JobStatus::kRunning) return to == JobStatus::kFailed || to == JobStatus::kCancelled;
  return false;
}

absl::Status ValidateResult(const CalibrationResult& r) {
  auto bad = [&](const std::string& what) {
    return absl::InvalidArgumentError(
        absl::StrCat("calibration result of job ", r.job_id, ": ", what));
  };
  for (const DeviceDelayEstimate& d : r.delays) {
    if (d.device.empty()) return bad("delay device = '' is not accepted; expected a device id");
    if (!std::isfinite(d.delay_ticks) || std::isinf(d.std_error_ticks) || d.std_error_ticks < 0) {
      return bad(absl::StrCat("device '", d.device, "' delay_ticks = ", d.delay_ticks,
                              ", std_error_ticks = ", d.std_error_ticks,
                              " are not accepted; expected a finite delay and a std error >= 0 "
                              "(NaN: the method has none)"));
    }
  }
  if (!r.verdict.empty() && r.verdict != "good" && r.verdict != "suspect" && r.verdict != "bad") {
    return bad(absl::StrCat("verdict = '", r.verdict,
                            "' is not accepted; expected good, suspect, bad or empty"));
  }
  for (const std::string& reason : r.verdict_reasons) {
    if (reason.empty() || reason.find('\n') != std::string::npos) {
      return bad("a verdict reason must be one non-empty line");
    }
  }
  for (const PairResidual& p : r.pairs) {
    if (p.initiator.empty() || p.responder.empty()) {
      return bad("pair with an empty device id is not accepted");
    }
    for (double v :
         {p.reference_distance_m, p.mean_error_before_m, p.mean_error_after_m, p.std_m}) {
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
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<CalibrationJob> CalibrationStore::CreateJob(const std::string& method,
                                                           const std::string& parameters) {
  if (method.empty()) {
    return absl::InvalidArgumentError(
        "calibration method = '' is not accepted; expected a method name");
  }
  CalibrationJob job;
  STORAGE_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    STORAGE_ASSIGN_OR_RETURN(
        Statement * stmt,
        w.db.Prepare("INSERT INTO calibration_jobs (method, parameters, status, created_ns) "
                     "VALUES (?1, ?2, 'queued', ?3)"));
    stmt->Bind(1, method);
    stmt->Bind(2, parameters);
    stmt->Bind(3, w.now_ns);
    STORAGE_RETURN_IF_ERROR(stmt->Run("create calibration job"));
    STORAGE_ASSIGN_OR_RETURN(job, ReadJob(w.db, sqlite3_last_insert_rowid(w.db.get())));
    return absl::OkStatus();
  }));
  return job;
}

absl::StatusOr<CalibrationJob> CalibrationStore::SetStatus(int64_t job_id, JobStatus status,
                                                           const std::string& error) {
  if (status == JobStatus::kFailed && error.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("job ", job_id, ": status failed needs an error message"));
  }
  CalibrationJob job;
  STORAGE_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    STORAGE_ASSIGN_OR_RETURN(CalibrationJob current, ReadJob(w.db, job_id));
    if (!TransitionAllowed(current.status, status)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "calibration job ", job_id, " cannot go from ", JobStatusName(current.status), " to ",
          JobStatusName(status),
          status == JobStatus::kSucceeded ? " (a job succeeds through Complete with its result)"
                                          : ""));
    }
    STORAGE_ASSIGN_OR_RETURN(
        Statement * stmt,
        w.db.Prepare("UPDATE calibration_jobs SET status = ?2, error = ?3, "
                     "started_ns = coalesce(started_ns, ?4), finished_ns = ?5 WHERE id = ?1"));
    stmt->Bind(1, job_id);
    stmt->Bind(2, JobStatusName(status));
    stmt->Bind(3, error);
    stmt->Bind(4, status == JobStatus::kRunning ? std::optional<int64_t>(w.now_ns) : std::nullopt);
    stmt->Bind(5, IsTerminal(status) ? std::optional<int64_t>(w.now_ns) : std::nullopt);
    STORAGE_RETURN_IF_ERROR(stmt->Run("update calibration job"));
    STORAGE_ASSIGN_OR_RETURN(job, ReadJob(w.db, job_id));
    return absl::OkStatus();
  }));
  return job;
}

absl::Status CalibrationStore::SetProgress(int64_t job_id, double progress) {
  if (!(progress >= 0 && progress <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("job ", job_id, ": progress = ", progress,
                                                   " is not accepted; expected [0, 1]"));
  }
  return context_->writer->Run([&](WriteContext& w) -> absl::Status {
    STORAGE_ASSIGN_OR_RETURN(CalibrationJob current, ReadJob(w.db, job_id));
    if (current.status != JobStatus::kRunning) {
      return absl::FailedPreconditionError(absl::StrCat("calibration job ", job_id, " is ",
                                                        JobStatusName(current.status),
                                                        "; only a running job reports progress"));
    }
    STORAGE_ASSIGN_OR_RETURN(
        Statement * stmt, w.db.Prepare("UPDATE calibration_jobs SET progress = ?2 WHERE id = ?1"));
    stmt->Bind(1, job_id);
    stmt->Bind(2, progress);
    return stmt->Run("update job progress");
  });
}

absl::StatusOr<CalibrationJob> CalibrationStore::Complete(const CalibrationResult& result) {
  STORAGE_RETURN_IF_ERROR(ValidateResult(result));
  CalibrationJob job;
  STORAGE_RETURN_IF_ERROR(context_->writer->Run([&](WriteContext& w) -> absl::Status {
    STORAGE_ASSIGN_OR_RETURN(CalibrationJob current, ReadJob(w.db, result.job_id));
    if (current.status != JobStatus::kRunning) {
      return absl::FailedPreconditionError(absl::StrCat("calibration job ", result.job_id, " is ",
                                                        JobStatusName(current.status),
                                                        "; only a running job can complete"));
    }
    STORAGE_ASSIGN_OR_RETURN(
        Statement * delay,
        w.db.Prepare("INSERT INTO calibration_delays (job_id, device, delay_ticks, "
                     "std_error_ticks, resolved) VALUES (?1, ?2, ?3, ?4, ?5)"));
    for (const DeviceDelayEstimate& d : result.delays) {
      delay->Bind(1, result.job_id);
      delay->Bind(2, d.device);
      delay->Bind(3, d.delay_ticks);
      delay->Bind(4, d.std_error_ticks);  // NaN binds as NULL
      delay->Bind(5, int64_t{d.resolved ? 1 : 0});
      STORAGE_RETURN_IF_ERROR(delay->Run("store delay of '" + d.device + "'"));
    }
    STORAGE_ASSIGN_OR_RETURN(
        Statement * pair,
        w.db.Prepare("INSERT INTO calibration_pairs (job_id, initiator, responder, "
                     "reference_distance_m, samples, mean_error_before_m, mean_error_after_m, "
                     "std_m) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)"));
    for (const PairResidual& p : result.pairs) {
      pair->Bind(1, result.job_id);
      pair->Bind(2, p.initiator);
      pair->Bind(3, p.responder);
      pair->Bind(4, p.reference_distance_m);
      pair->Bind(5, p.samples);
      pair->Bind(6, p.mean_error_before_m);
      pair->Bind(7, p.mean_error_after_m);
      pair->Bind(8, p.std_m);
      STORAGE_RETURN_IF_ERROR(pair->Run("store residual of " + p.initiator + "->" + p.responder));
    }
    STORAGE_ASSIGN_OR_RETURN(
        Statement * done,
        w.db.Prepare("UPDATE calibration_jobs SET status = 'succeeded', progress = 1, "
                     "error = '', finished_ns = ?2, verdict = ?3, verdict_reasons = ?4 "
                     "WHERE id = ?1"));
    std::string reasons;
    for (const std::string& r : result.verdict_reasons) {
      absl::StrAppend(&reasons, reasons.empty() ? "" : "\n", r);
    }
    done->Bind(1, result.job_id);
    done->Bind(2, w.now_ns);
    done->Bind(3, result.verdict);
    done->Bind(4, reasons);
    STORAGE_RETURN_IF_ERROR(done->Run("complete calibration job"));
    STORAGE_ASSIGN_OR_RETURN(job, ReadJob(w.db, result.job_id));
    return absl::OkStatus();
  }));
  return job;
}

absl::StatusOr<CalibrationJob> CalibrationStore::GetJob(int64_t job_id) {
  return internal::WithReadSnapshot(*context_->readers,
                                    [&](Connection& db) { return ReadJob(db, job_id); });
}

absl::StatusOr<std::vector<CalibrationJob>> CalibrationStore::ListJobs(int limit) {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<std::vector<CalibrationJob>> {
        STORAGE_ASSIGN_OR_RETURN(
            Statement * ids,
            db.Prepare("SELECT id FROM calibration_jobs ORDER BY id DESC LIMIT ?1"));
        ids->Bind(1, int64_t{limit > 0 ? limit : -1});
        std::vector<int64_t> job_ids;
        for (;;) {
          STORAGE_ASSIGN_OR_RETURN(bool row, ids->Step("list calibration jobs"));
          if (!row) break;
          job_ids.push_back(ids->Int(0));
        }
        std::vector<CalibrationJob> jobs;
        for (int64_t id : job_ids) {
          STORAGE_ASSIGN_OR_RETURN(CalibrationJob job, ReadJob(db, id));
          jobs.push_back(std::move(job));
        }
        return jobs;
      });
}

absl::StatusOr<CalibrationResult> CalibrationStore::GetResult(int64_t job_id) {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<CalibrationResult> {
        STORAGE_ASSIGN_OR_RETURN(CalibrationJob job, ReadJob(db, job_id));
        if (job.status != JobStatus::kSucceeded) {
          return absl::NotFoundError(absl::StrCat("calibration job ", job_id, " has no result (",
                                                  JobStatusName(job.status), ")"));
        }
        CalibrationResult result;
        result.job_id = job_id;
        result.verdict = job.verdict;
        result.verdict_reasons = job.verdict_reasons;
        STORAGE_ASSIGN_OR_RETURN(
            Statement * delays,
            db.Prepare("SELECT device, delay_ticks, std_error_ticks, resolved FROM "
                       "calibration_delays WHERE job_id = ?1 ORDER BY device"));
        delays->Bind(1, job_id);
        for (;;) {
          STORAGE_ASSIGN_OR_RETURN(bool row, delays->Step("read calibration delays"));
          if (!row) break;
          const double std_error =
              delays->IsNull(2) ? std::numeric_limits<double>::quiet_NaN() : delays->Double(2);
          result.delays.push_back(
              {delays->Text(0), delays->Double(1), std_error, delays->Int(3) != 0});
        }
        STORAGE_ASSIGN_OR_RETURN(
            Statement * pairs,
            db.Prepare("SELECT initiator, responder, reference_distance_m, samples, "
                       "mean_error_before_m, mean_error_after_m, std_m FROM calibration_pairs "
                       "WHERE job_id = ?1 ORDER BY initiator, responder"));
        pairs->Bind(1, job_id);
        for (;;) {
          STORAGE_ASSIGN_OR_RETURN(bool row, pairs->Step("read calibration residuals"));
          if (!row) break;
          result.pairs.push_back({pairs->Text(0), pairs->Text(1), pairs->Double(2), pairs->Int(3),
                                  pairs->Double(4), pairs->Double(5), pairs->Double(6)});
        }
        return result;
      });
}

absl::Status CalibrationStore::SetActive(int64_t job_id) {
  return context_->writer->Run([&](WriteContext& w) -> absl::Status {
    STORAGE_ASSIGN_OR_RETURN(CalibrationJob job, ReadJob(w.db, job_id));
    if (job.status != JobStatus::kSucceeded) {
      return absl::FailedPreconditionError(absl::StrCat("calibration job ", job_id, " is ",
                                                        JobStatusName(job.status),
                                                        "; only a succeeded job can be active"));
    }
    STORAGE_ASSIGN_OR_RETURN(
        Statement * stmt,
        w.db.Prepare("INSERT INTO active_calibration (singleton, job_id, activated_ns) "
                     "VALUES (1, ?1, ?2) ON CONFLICT (singleton) DO UPDATE SET "
                     "job_id = excluded.job_id, activated_ns = excluded.activated_ns"));
    stmt->Bind(1, job_id);
    stmt->Bind(2, w.now_ns);
    return stmt->Run("activate calibration");
  });
}

absl::StatusOr<std::optional<ActiveCalibration>> CalibrationStore::GetActive() {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<std::optional<ActiveCalibration>> {
        STORAGE_ASSIGN_OR_RETURN(Statement * stmt,
                                 db.Prepare("SELECT job_id, activated_ns FROM active_calibration"));
        STORAGE_ASSIGN_OR_RETURN(bool row, stmt->Step("read active calibration"));
        if (!row) return std::optional<ActiveCalibration>();
        ActiveCalibration active{stmt->Int(0), stmt->Int(1)};
        stmt->Reset();
        return std::optional<ActiveCalibration>(active);
      });
}

}  // namespace uwb::storage
