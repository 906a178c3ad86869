// uwbctl calibrate and uwbctl calibration list|show|activate|compare|cancel|config.
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/calibration_request.h"
#include "client/cli_time.h"
#include "client/uwbctl/command.h"
#include "client/uwbctl/pages.h"
#include "server/core/calibration/reference.h"
#include "server/core/calibration/report.h"
#include "server/core/status_macros.h"
#include "server/wire/calibration_convert.h"
#include "uwb/v1/calibration.grpc.pb.h"

namespace uwb::uwbctl {
namespace {

template <typename Request, typename Response, typename Method>
absl::Status Call(const Context& c, Method method, const Request& request, Response* response) {
  auto stub = MakeStub<v1::Calibration>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  return ServerError(((**stub).*method)(&context, request, response));
}

std::vector<std::string> SplitList(const std::string& text) {
  return absl::StrSplit(text, ',', absl::SkipEmpty());
}

absl::StatusOr<std::vector<int64_t>> JobIds(const Context& c, size_t min, size_t max) {
  if (c.words.size() < min || c.words.size() > max) {
    return absl::InvalidArgumentError(
        absl::StrCat("expected ", min == max ? absl::StrCat(min) : absl::StrCat(min, " or more"),
                     " job ID(s); got ", c.words.size()));
  }
  std::vector<int64_t> ids;
  for (const std::string& w : c.words) {
    int64_t id = 0;
    if (!absl::SimpleAtoi(w, &id) || id <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("job ID '", w, "' is not accepted; expected a positive integer"));
    }
    ids.push_back(id);
  }
  return ids;
}

std::string StatusText(v1::JobStatus s) {
  return client::CliEnumWord(*v1::JobStatus_descriptor()->FindValueByNumber(s));
}

std::vector<std::string> MethodNames() {
  std::vector<std::string> names;
  for (const calibration::MethodInfo& m : calibration::MethodTable()) names.emplace_back(m.name);
  return names;
}

// The method's word ("best"), as --method takes it.
std::string MethodText(v1::CalibrationMethod m) {
  absl::StatusOr<calibration::Method> method = wire::MethodFromProto(m);
  return method.ok() ? calibration::MethodName(*method) : "-";
}

// A pairs file named in --reference, read here: the server (and the engine) read no files.
absl::StatusOr<std::string> ReadPairsFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    return absl::NotFoundError(absl::StrCat("--reference: cannot read pairs file '", path, "'"));
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

absl::Status WriteCsv(const std::string& prefix,
                      const std::vector<calibration::CalibrationResult>& r) {
  for (const auto& [suffix, text] : {std::pair{"-devices.csv", calibration::DeviceCsv(r)},
                                     std::pair{"-pairs.csv", calibration::PairCsv(r)}}) {
    const std::string path = prefix + suffix;
    std::ofstream out(path);
    out << text;
    if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot write '", path, "'"));
    std::cerr << "wrote " << path << "\n";
  }
  return absl::OkStatus();
}

std::string VerdictText(v1::CalibrationVerdict verdict) {
  if (verdict == v1::CALIBRATION_VERDICT_UNSPECIFIED) return "-";
  return client::CliEnumWord(*v1::CalibrationVerdict_descriptor()->FindValueByNumber(verdict));
}

// Prints one finished job: JSON, or the device and pair tables; the job's failure as a status.
absl::Status PrintJob(const Context& c, const v1::CalibrationJob& job) {
  if (c.json) {
    PrintJson(job);
  } else if (job.status() == v1::JOB_STATUS_SUCCEEDED) {
    const std::vector<calibration::CalibrationResult> results = {wire::ReportFromProto(job)};
    std::cout << absl::StrFormat("calibration job %d (%s)%s\n\n", job.job_id(),
                                 MethodText(job.method()), job.active() ? ", active" : "")
              << calibration::FormatDeviceTable(results) << "\n"
              << calibration::FormatPairTable(results)
              << "\nverdict: " << VerdictText(job.verdict()) << "\n";
    for (const v1::ExcludedPair& e : job.report().excluded_pairs()) {
      std::cout << absl::StrFormat("excluded: %s->%s (%d samples): %s\n", e.initiator(),
                                   e.responder(), e.samples(), e.reason());
    }
    for (const std::string& reason : job.verdict_reasons()) std::cout << "  - " << reason << "\n";
  } else {
    std::cout << absl::StrFormat("calibration job %d (%s): %s %.0f%%\n", job.job_id(),
                                 MethodText(job.method()), StatusText(job.status()),
                                 job.progress_percent());
  }
  if (!c.flags->String("csv").empty() && job.status() == v1::JOB_STATUS_SUCCEEDED) {
    if (auto s = WriteCsv(c.flags->String("csv"), {wire::ReportFromProto(job)}); !s.ok()) return s;
  }
  if (job.status() == v1::JOB_STATUS_FAILED) {
    return ServerError(absl::Status(static_cast<absl::StatusCode>(job.error_code()),
                                    absl::StrCat("job ", job.job_id(), " failed: ", job.error())));
  }
  if (job.status() == v1::JOB_STATUS_CANCELLED) {
    return ServerError(absl::CancelledError(absl::StrCat("job ", job.job_id(), " was cancelled")));
  }
  return absl::OkStatus();
}

absl::Status Calibrate(const Context& c) {
  v1::StartCalibrationRequest request;
  if (c.flags->String("method").empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--method is required: ", calibration::MethodNameList()));
  }
  if (c.flags->String("reference").empty()) {
    return absl::InvalidArgumentError(
        "--reference is required: jig:<metres>, surveyed and/or pairs:<file.csv>");
  }
  absl::StatusOr<v1::StartCalibrationRequest> words = client::CalibrationRequestFromWords(
      c.flags->String("method"), c.flags->String("reference"), ReadPairsFile);
  if (!words.ok()) {
    if (words.status().code() != absl::StatusCode::kInvalidArgument) return words.status();
    return absl::InvalidArgumentError(absl::StrCat("--", words.status().message()));
  }
  request = *std::move(words);
  for (const std::string& d : SplitList(c.flags->String("devices"))) {
    request.add_devices(d);
  }
  absl::StatusOr<int64_t> min_samples = c.flags->Int("min-samples", 1, 1000000000);
  absl::StatusOr<int64_t> seed = c.flags->Int("seed", 1, INT64_MAX);
  absl::StatusOr<int64_t> from = WindowStart(c);
  absl::StatusOr<int64_t> to = client::ParseTimeNs("--to", c.flags->String("to"));
  for (const absl::Status& s : {min_samples.status(), seed.status(), from.status(), to.status()}) {
    if (!s.ok()) return s;
  }
  request.set_min_samples_per_pair(*min_samples);
  request.set_seed(static_cast<uint64_t>(*seed));
  request.set_from_ns(*from);
  request.set_to_ns(*to);

  v1::CalibrationJob job;
  if (auto s = Call(c, &v1::Calibration::Stub::StartCalibration, request, &job); !s.ok()) {
    return s;
  }
  if (!c.flags->Bool("wait")) {
    if (c.json) {
      PrintJson(job);
    } else {
      std::cout << "started calibration job " << job.job_id() << " (" << MethodText(job.method())
                << "); follow it with `uwbctl calibration show " << job.job_id() << "`\n";
    }
    return absl::OkStatus();
  }
  auto stub = MakeStub<v1::Calibration>(c);
  if (!stub.ok()) return stub.status();
  grpc::ClientContext context;
  client::AttachToken(c.connection, context);
  v1::WatchJobRequest watch;
  watch.set_job_id(job.job_id());
  auto reader = (*stub)->WatchJob(&context, watch);
  // With --json every update is a line of NDJSON on stdout (the last one, with the report, is
  // the result); otherwise progress goes to stderr: redrawn in place on a terminal, one line
  // per change of status or whole percent elsewhere (logs, pipes).
  const bool tty = isatty(STDERR_FILENO) == 1;
  std::string last_line;
  bool finished = false;
  for (v1::CalibrationJob update; reader->Read(&update);) {
    job = update;
    finished = job.status() == v1::JOB_STATUS_SUCCEEDED || job.status() == v1::JOB_STATUS_FAILED ||
               job.status() == v1::JOB_STATUS_CANCELLED;
    if (c.json) {
      if (!finished) {
        PrintJson(job);
        std::cout.flush();
      }
      continue;
    }
    const std::string line = absl::StrFormat("job %d: %-9s %3.0f%%", job.job_id(),
                                             StatusText(job.status()), job.progress_percent());
    if (line == last_line) continue;
    last_line = line;
    std::cerr << (tty ? "\r" : "") << line << (tty ? "" : "\n");
  }
  if (!c.json && tty) std::cerr << "\n";
  if (auto s = ServerError(reader->Finish()); !s.ok()) return s;
  if (!finished) {
    return ServerError(absl::UnavailableError(
        absl::StrCat("the server ended the watch of job ", job.job_id(), " before it finished (",
                     StatusText(job.status()), "); follow it with `uwbctl calibration show ",
                     job.job_id(), "`")));
  }
  return PrintJob(c, job);
}

absl::Status List(const Context& c) {
  v1::ListJobsRequest request;
  UWB_ASSIGN_OR_RETURN(int64_t limit, c.flags->Int("limit", 0, 100000));
  request.set_limit(static_cast<int32_t>(limit));
  v1::ListJobsResponse response;
  if (auto s = ReadPages(
          request,
          [&](const v1::ListJobsRequest& r, v1::ListJobsResponse* page) {
            return Call(c, &v1::Calibration::Stub::ListJobs, r, page);
          },
          [](v1::ListJobsResponse& r) { return r.mutable_jobs(); }, &response, limit);
      !s.ok()) {
    return s;
  }
  if (c.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat("%6s %-9s %-10s %5s %-6s %-8s %-24s %s\n", "JOB", "METHOD", "STATUS",
                               "DONE", "ACTIVE", "VERDICT", "CREATED (UTC)",
                               "ERROR / FIRST REASON");
  for (const v1::CalibrationJob& j : response.jobs()) {
    const std::string note = !j.error().empty()             ? j.error()
                             : j.verdict_reasons_size() > 0 ? j.verdict_reasons(0)
                                                            : "";
    std::cout << absl::StrFormat(
        "%6d %-9s %-10s %4.0f%% %-6s %-8s %-24s %s\n", j.job_id(), MethodText(j.method()),
        StatusText(j.status()), j.progress_percent(), j.active() ? "yes" : "",
        VerdictText(j.verdict()), client::FormatTimeNs(j.created_ns()), note);
  }
  return absl::OkStatus();
}

absl::Status Show(const Context& c) {
  UWB_ASSIGN_OR_RETURN(std::vector<int64_t> ids, JobIds(c, 1, 1));
  v1::GetJobRequest request;
  request.set_job_id((ids)[0]);
  v1::CalibrationJob job;
  if (auto s = Call(c, &v1::Calibration::Stub::GetJob, request, &job); !s.ok()) return s;
  return PrintJob(c, job);
}

absl::Status Compare(const Context& c) {
  UWB_ASSIGN_OR_RETURN(std::vector<int64_t> ids, JobIds(c, 1, 100));
  std::vector<calibration::CalibrationResult> results;
  v1::ListJobsResponse jobs;  // for --json: the jobs with their reports, in order
  for (int64_t id : ids) {
    v1::GetJobRequest request;
    request.set_job_id(id);
    v1::CalibrationJob* job = jobs.add_jobs();
    if (auto s = Call(c, &v1::Calibration::Stub::GetJob, request, job); !s.ok()) return s;
    if (job->status() != v1::JOB_STATUS_SUCCEEDED) {
      return absl::FailedPreconditionError(absl::StrCat(
          "job ", id, " is ", StatusText(job->status()), "; only succeeded jobs have a report"));
    }
    results.push_back(wire::ReportFromProto(*job));
  }
  if (c.json) {
    PrintJson(jobs);
  } else {
    std::cout << calibration::FormatDeviceTable(results) << "\n"
              << calibration::FormatPairTable(results);
  }
  if (!c.flags->String("csv").empty()) return WriteCsv(c.flags->String("csv"), results);
  return absl::OkStatus();
}

absl::Status Activate(const Context& c) {
  UWB_ASSIGN_OR_RETURN(std::vector<int64_t> ids, JobIds(c, 1, 1));
  v1::ActivateCalibrationRequest request;
  request.set_job_id((ids)[0]);
  request.set_force(c.flags->Bool("force"));
  v1::ActivateCalibrationResponse response;
  if (auto s = Call(c, &v1::Calibration::Stub::ActivateCalibration, request, &response); !s.ok()) {
    return s;
  }
  if (c.json) {
    PrintJson(response);
  } else {
    std::cout << "calibration " << response.job_id() << " is now active\n";
  }
  return absl::OkStatus();
}

absl::Status Cancel(const Context& c) {
  UWB_ASSIGN_OR_RETURN(std::vector<int64_t> ids, JobIds(c, 1, 1));
  v1::CancelJobRequest request;
  request.set_job_id((ids)[0]);
  v1::CalibrationJob job;
  if (auto s = Call(c, &v1::Calibration::Stub::CancelJob, request, &job); !s.ok()) return s;
  if (c.json) {
    PrintJson(job);
  } else {
    std::cout << "job " << job.job_id() << ": " << StatusText(job.status()) << "\n";
  }
  return absl::OkStatus();
}

absl::Status Config(const Context& c) {
  v1::GetDeviceConfigRequest request;
  for (const std::string& d : SplitList(c.flags->String("devices"))) {
    request.add_devices(d);
  }
  UWB_ASSIGN_OR_RETURN(int64_t job, c.flags->Int("job", 0, INT64_MAX));
  request.set_job_id(job);
  v1::GetDeviceConfigResponse response;
  if (auto s = Call(c, &v1::Calibration::Stub::GetDeviceConfig, request, &response); !s.ok()) {
    return s;
  }
  if (c.json) {
    PrintJson(response);
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat("calibration %d\n%-16s %14s %14s %14s\n", response.job_id(), "ID",
                               "TX_ANT_DLY", "RX_ANT_DLY", "DELAY (ticks)");
  std::vector<v1::DeviceConfig> devices(response.devices().begin(), response.devices().end());
  std::sort(devices.begin(), devices.end(),
            [](const auto& a, const auto& b) { return NaturalLess(a.id(), b.id()); });
  for (const v1::DeviceConfig& d : devices) {
    std::cout << absl::StrFormat("%-16s %14d %14d %14.2f\n", d.id(), d.tx_antenna_delay_ticks(),
                                 d.rx_antenna_delay_ticks(), d.delay_ticks());
  }
  return absl::OkStatus();
}

}  // namespace

std::vector<Command> CalibrationCommands() {
  const FlagSpec csv = {"csv", "", "also write PREFIX-devices.csv and PREFIX-pairs.csv"};
  return {
      {"calibrate",
       "--method M --reference R [--devices A,B,...] [--from T|--since D] [--to T] [--wait]",
       absl::StrCat("start a fleet calibration job (M: ", absl::StrJoin(MethodNames(), "|"),
                    "; R: jig:<m>, surveyed, pairs:<file.csv>, comma-separated)"),
       {{"method", "", calibration::MethodNameList()},
        {"reference", "", "jig:<metres>, surveyed, pairs:<file.csv> (a,b,distance_m); mixable"},
        {"devices", "", "comma-separated devices to solve (default: all referenced)"},
        {"min-samples", "20", "pairs with fewer samples are excluded"},
        {"seed", "1", "particle swarm seed (paper)"},
        {"from", "0",
         "only samples at or after this time: Unix ns or RFC 3339 (2026-12-13T08:00Z)"},
        {"since", "", "only samples of this last duration (10m, 2h): --from now minus it"},
        {"to", "0", "only samples before this time, Unix ns or RFC 3339 (0: no limit)"},
        {"wait", "", "follow the job and print its report", true},
        csv},
       Calibrate},
      {"calibration list",
       "[--limit N]",
       "calibration jobs, newest first",
       {{"limit", "0", "at most N jobs (0: all)"}},
       List},
      {"calibration show", "ID", "a job's status and report", {csv}, Show},
      {"calibration compare",
       "ID ID ...",
       "the paper's Table 1 across jobs: one column per method",
       {csv},
       Compare},
      {"calibration activate",
       "ID [--force]",
       "make a succeeded job the live calibration (a bad verdict needs --force)",
       {{"force", "", "activate even a job whose verdict is bad", true}},
       Activate},
      {"calibration cancel", "ID", "cancel a queued or running job", {}, Cancel},
      {"calibration config",
       "[--job ID] [--devices A,B]",
       "antenna-delay register values to program (default: the active calibration)",
       {{"job", "0", "a specific job (0: the active calibration)"},
        {"devices", "", "comma-separated devices (default: all)"}},
       Config},
  };
}

}  // namespace uwb::uwbctl
