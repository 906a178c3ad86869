// uwb-sim: simulated DW1000 fleets. `jig` and `site` write a CSV sample log (--out) and the
// ground truth (--truth); `evaluate` compares a log against a truth file pair by pair.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli_json.h"
#include "client/cli_time.h"
#include "client/fleet_file.h"
#include "client/sample_log.h"
#include "client/sim/evaluate.h"
#include "client/sim/live_gateway.h"
#include "client/sim/scenario.h"
#include "client/sim/truth_io.h"
#include "server/core/status_macros.h"
#include "server/util/flags.h"
#include "server/wire/calibration_convert.h"
#include "uwb/v1/calibration.pb.h"
#include "uwb/v1/positioning.pb.h"

namespace uwb::sim {
namespace {

constexpr char kUsage[] = R"(usage: uwb-sim COMMAND [flags]
commands:
  jig       N devices, every pair ranged at one known distance (the paper's calibration jig)
  site      anchors at surveyed positions ranging with each other, tags walking among them
  gateway   a live gateway: simulates a site and streams it to a uwb-server at --rate
  evaluate  per-pair range error of a sample log against the simulator's truth
  check-delays  a calibration's delays (uwbctl calibration show ID --json) against the truth
  check-positions  live fixes (uwbctl positions track TAG --json) against the tag paths
run 'uwb-sim COMMAND --help' (or -h) for the flags of a command
  --version                  print the version and git revision
exit codes: 0 ok, 1 failed, 2 usage (a bad command line; nothing was done), 3 partial (gateway:
some samples were rejected))";

std::vector<FlagSpec> CommonSpecs() {
  return {
      {"seed", "1", "random seed; the same seed gives the same fleet and samples"},
      {"out", "", "CSV sample log to write (required, except for gateway)"},
      {"truth", "", "ground-truth JSON to write"},
      {"fleet", "",
       "fleet CSV to write (id,role,x_m,y_m,z_m,delay_ticks: the survey, for devices import)"},
      {"delay-mean-ticks", "32872", "mean total antenna delay T_d = T_tx + T_rx, ticks"},
      {"delay-spread-ticks", "40", "sigma of the total delay across units, ticks"},
      {"max-ppm", "20", "crystal offsets uniform in +-max-ppm"},
      {"reply-us", "300", "responder reply time, microseconds"},
      {"reply-asymmetry-us", "200", "initiator reply is longer by this, microseconds"},
      {"reply-jitter-us", "20", "uniform jitter on each reply, microseconds"},
      {"rx-noise-ticks", "8", "sigma of RX timestamp noise, ticks (8 -> ~2.3 cm ranging)"},
      {"nlos-fraction", "0", "share of exchanges with NLOS excess path"},
      {"nlos-min-m", "0.1", "NLOS excess path lower bound, metres"},
      {"nlos-max-m", "1.0", "NLOS excess path upper bound, metres"},
      {"anchor-nlos-fraction", "",
       "site: NLOS share of anchor-anchor exchanges (default: nlos-fraction)"},
      {"tag-nlos-fraction", "",
       "site: NLOS share of tag-anchor exchanges (default: nlos-fraction)"},
      {"interval-ms", "10", "gap between exchanges of a pair, milliseconds"},
      {"gateway", "gw-1", "gateway id written to the log"},
      {"help", "", "show the flags", true},
  };
}

absl::Status ParamsFromFlags(const FlagSet& f, FleetParams& fleet, RadioParams& radio) {
  struct DoubleFlag {
    const char* name;
    double* target;
    double min, max;
  };
  const DoubleFlag doubles[] = {
      {"delay-mean-ticks", &fleet.delay_mean_ticks, 0, 65535},
      {"delay-spread-ticks", &fleet.delay_spread_ticks, 0, 5000},
      {"max-ppm", &fleet.max_ppm, 0, 100},
      {"reply-us", &radio.reply_us, 50, 500000},
      {"reply-asymmetry-us", &radio.reply_asymmetry_us, 0, 500000},
      {"reply-jitter-us", &radio.reply_jitter_us, 0, 40},
      {"rx-noise-ticks", &radio.rx_noise_ticks, 0, 1000},
      {"nlos-fraction", &radio.nlos_fraction, 0, 1},
      {"nlos-min-m", &radio.nlos_min_m, 0, 100},
      {"nlos-max-m", &radio.nlos_max_m, 0, 100},
      {"interval-ms", &radio.interval_ms, 0, 60000},
  };
  for (const DoubleFlag& d : doubles) {
    UWB_ASSIGN_OR_RETURN(double v, f.Double(d.name, d.min, d.max));
    *d.target = v;
  }
  if (radio.nlos_max_m < radio.nlos_min_m) {
    return absl::InvalidArgumentError(absl::StrFormat("--nlos-max-m %g is below --nlos-min-m %g",
                                                      radio.nlos_max_m, radio.nlos_min_m));
  }
  for (auto [name, target] : {std::pair{"anchor-nlos-fraction", &radio.anchor_nlos_fraction},
                              std::pair{"tag-nlos-fraction", &radio.tag_nlos_fraction}}) {
    if (!f.Given(name)) continue;
    UWB_ASSIGN_OR_RETURN(double v, f.Double(name, 0, 1));
    *target = v;
  }
  radio.gateway = f.String("gateway");
  return absl::OkStatus();
}

absl::Status WriteOutputs(const FlagSet& f, const Simulation& sim) {
  if (!f.String("truth").empty()) {
    UWB_RETURN_IF_ERROR(WriteTruthJson(f.String("truth"), sim.truth));
  }
  if (!f.String("fleet").empty()) {
    std::vector<FleetEntry> fleet;
    for (const TruthDevice& d : sim.truth.devices) {
      FleetEntry e{d.id, d.is_anchor ? "anchor" : "tag", std::nullopt, std::nullopt};
      if (d.position_m) e.position_m = {d.position_m->x(), d.position_m->y(), d.position_m->z()};
      fleet.push_back(std::move(e));
    }
    UWB_RETURN_IF_ERROR(WriteFleetFile(f.String("fleet"), fleet));
  }
  if (f.String("out").empty()) return absl::OkStatus();
  UWB_RETURN_IF_ERROR(WriteSampleLogFile(f.String("out"), sim.samples));
  std::cerr << "wrote " << sim.samples.size() << " samples of " << sim.truth.devices.size()
            << " devices to " << f.String("out") << "\n";
  return absl::OkStatus();
}

// `gateway`: streams the simulated samples to a server in real time, as a live gateway would.
absl::Status StreamToServer(const FlagSet& f, const Simulation& sim) {
  absl::StatusOr<double> rate = f.Double("rate", 0, 1e7);
  absl::StatusOr<int64_t> batch = f.Int("batch-size", 1, 10000);
  absl::StatusOr<int64_t> max_reconnects = f.Int("max-reconnects", -1, 1000000);
  if (!rate.ok()) return rate.status();
  if (!batch.ok()) return batch.status();
  if (!max_reconnects.ok()) return max_reconnects.status();
  client::Connection connection;
  connection.server = f.String("server");
  connection.token = f.String("token");
  if (f.Given("token-file")) {
    if (f.Given("token"))
      return absl::InvalidArgumentError("give --token or --token-file, not both");
    std::string warning;
    UWB_ASSIGN_OR_RETURN(std::string token,
                         client::ReadTokenFile(f.String("token-file"), &warning));
    if (!warning.empty()) std::cerr << "uwb-sim gateway: warning: " << warning << "\n";
    connection.token = token;
  }
  if (connection.token.empty() && std::getenv("UWB_TOKEN") != nullptr) {
    connection.token = std::getenv("UWB_TOKEN");
  }
  UWB_RETURN_IF_ERROR(client::CheckTokenBytes(connection.token, "--token"));
  connection.tls_ca_path = f.String("tls-ca");
  connection.tls_server_name = f.String("tls-server-name");
  client::GatewayOptions options;
  options.gateway_id = f.String("gateway");
  options.batch_size = static_cast<int>(*batch);
  options.max_reconnects = static_cast<int>(*max_reconnects);
  // One line per failed attempt (a server that is down, refusing the token, full), so a
  // gateway that cannot deliver is never silent.
  options.on_retry = [gateway = options.gateway_id](const client::RetryEvent& e) {
    std::cerr << "uwb-sim gateway: " << client::DescribeRetry(gateway, e) << "\n";
  };
  std::cerr << "uwb-sim gateway: streaming " << sim.samples.size() << " samples to "
            << connection.server << " as gateway " << options.gateway_id << "\n";
  LiveGatewayReport report;
  if (absl::Status s = StreamLive(sim.samples, connection, options, *rate, report); !s.ok()) {
    return s;
  }
  std::cerr << "streamed " << report.totals.samples_acked << " samples in " << report.seconds
            << " s: " << report.totals.accepted << " accepted (newly stored), "
            << report.totals.duplicates << " duplicates, " << report.totals.rejected
            << " rejected, " << report.totals.reconnects << " reconnects\n";
  if (report.totals.rejected > 0) {  // partial, as uwbctl ingest: exit 3
    absl::Status partial = absl::DataLossError(absl::StrCat(
        report.totals.rejected, " samples were rejected by the server; the rest are stored"));
    partial.SetPayload("uwb-sim/partial", absl::Cord("1"));
    return partial;
  }
  return absl::OkStatus();
}

absl::Status RunScenario(const std::string& command, const std::vector<std::string>& args) {
  std::vector<FlagSpec> specs = CommonSpecs();
  if (command == "jig") {
    specs.insert(specs.end(), {{"devices", "4", "number of devices on the jig"},
                               {"distance", "2", "distance of every pair, metres"},
                               {"samples", "900", "exchanges per pair"}});
  } else {
    if (command == "gateway") {
      specs.insert(specs.end(),
                   {{"server", "127.0.0.1:50051", "uwb-server address, host:port"},
                    {"token", "", "bearer token with the gateway role (default: $UWB_TOKEN)"},
                    {"token-file", "", "read the bearer token from this file"},
                    {"tls-ca", "", "PEM CA bundle: connect with TLS"},
                    {"tls-server-name", "", "name expected in the server's certificate"},
                    {"rate", "1000", "samples per second to send (0: as fast as possible)"},
                    {"batch-size", "500", "samples per batch"},
                    {"max-reconnects", "-1",
                     "give up (exit 1) after this many failed attempts in a row; -1: never"}});
    }
    specs.insert(
        specs.end(),
        {{"anchors", "8", "anchors along the room's walls"},
         {"tags", "2", "tags walking random paths"},
         {"3d", "", "anchors at alternating heights, tags at 0.8-1.8 m", true},
         {"room", "20x15x3", "room size X x Y x Z, metres"},
         {"anchor-samples", "100", "exchanges per anchor pair"},
         {"anchor-samples-max", "", "if set: per pair uniform in [anchor-samples, max]"},
         {"duration", "30", "tag phase length, seconds"},
         {"tag-rate", "10", "tag ranging epochs per second"},
         {"tag-speed", "1.0", "tag walking speed, m/s"},
         {"max-range", "60", "pairs farther apart do not range, metres"},
         {"anchor-height", "0", "2D: the z of every anchor, metres"},
         {"tag-height", "", "every tag at this z, metres (default: 0 in 2D, 0.8-1.8 in 3D)"}});
  }
  FlagSet f(specs);
  UWB_RETURN_IF_ERROR(f.Parse(args));
  if (f.Bool("help")) {
    std::cout << "usage: uwb-sim " << command << " [flags]\n" << f.Usage();
    return absl::OkStatus();
  }
  if (f.String("out").empty() && command != "gateway") {
    return absl::InvalidArgumentError("--out is required: the CSV sample log to write");
  }
  FleetParams fleet;
  RadioParams radio;
  UWB_RETURN_IF_ERROR(ParamsFromFlags(f, fleet, radio));
  UWB_ASSIGN_OR_RETURN(int64_t seed, f.Int("seed", 0, INT64_MAX));

  if (command == "jig") {
    JigParams jig;
    absl::StatusOr<int64_t> devices = f.Int("devices", 2, 1000);
    absl::StatusOr<double> distance = f.Double("distance", 0.1, 1000);
    absl::StatusOr<int64_t> samples = f.Int("samples", 1, 10000000);
    for (const absl::Status& s : {devices.status(), distance.status(), samples.status()}) {
      if (!s.ok()) return s;
    }
    jig.devices = static_cast<int>(*devices);
    jig.distance_m = *distance;
    jig.samples_per_pair = static_cast<int>(*samples);
    return WriteOutputs(f, SimulateJig(jig, fleet, radio, static_cast<uint64_t>(seed)));
  }

  SiteParams site;
  absl::StatusOr<int64_t> anchors = f.Int("anchors", 3, 1000);
  absl::StatusOr<int64_t> tags = f.Int("tags", 0, 10000);
  absl::StatusOr<int64_t> per_pair = f.Int("anchor-samples", 0, 10000000);
  absl::StatusOr<double> duration = f.Double("duration", 0, 86400);
  absl::StatusOr<double> rate = f.Double("tag-rate", 0.01, 1000);
  absl::StatusOr<double> speed = f.Double("tag-speed", 0, 50);
  absl::StatusOr<double> range = f.Double("max-range", 1, 10000);
  for (const absl::Status& s : {anchors.status(), tags.status(), per_pair.status(),
                                duration.status(), rate.status(), speed.status(), range.status()}) {
    if (!s.ok()) return s;
  }
  site.anchor_samples_min = site.anchor_samples_max = static_cast<int>(*per_pair);
  if (f.Given("anchor-samples-max")) {
    UWB_ASSIGN_OR_RETURN(int64_t max, f.Int("anchor-samples-max", *per_pair, 10000000));
    site.anchor_samples_max = static_cast<int>(max);
  }
  double x = 0, y = 0, z = 0;
  if (std::sscanf(f.String("room").c_str(), "%lfx%lfx%lf", &x, &y, &z) != 3 || x < 2 || y < 2 ||
      z < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("--room: '", f.String("room"),
                     "' is not accepted; expected XxYxZ metres, e.g. 20x15x3, "
                     "with X, Y >= 2 and Z >= 1"));
  }
  site.room_x_m = x;
  site.room_y_m = y;
  site.room_z_m = z;
  site.anchors = static_cast<int>(*anchors);
  site.tags = static_cast<int>(*tags);
  site.three_d = f.Bool("3d");
  site.duration_s = *duration;
  site.tag_rate_hz = *rate;
  site.tag_speed_mps = *speed;
  site.max_range_m = *range;
  UWB_ASSIGN_OR_RETURN(double anchor_height, f.Double("anchor-height", -100, 100));
  site.anchor_height_m = anchor_height;
  if (f.Given("tag-height")) {
    UWB_ASSIGN_OR_RETURN(double tag_height, f.Double("tag-height", -100, 100));
    site.tag_height_m = tag_height;
  }
  const Simulation sim = SimulateSite(site, fleet, radio, static_cast<uint64_t>(seed));
  UWB_RETURN_IF_ERROR(WriteOutputs(f, sim));
  return command == "gateway" ? StreamToServer(f, sim) : absl::OkStatus();
}

absl::Status RunEvaluate(const std::vector<std::string>& args) {
  FlagSet f({{"log", "", "CSV sample log to evaluate (required)"},
             {"truth", "", "ground-truth JSON written by uwb-sim (required)"},
             {"help", "", "show the flags", true}});
  UWB_RETURN_IF_ERROR(f.Parse(args));
  if (f.Bool("help")) {
    std::cout << "usage: uwb-sim evaluate --log s.csv --truth t.json\n" << f.Usage();
    return absl::OkStatus();
  }
  if (f.String("log").empty() || f.String("truth").empty()) {
    return absl::InvalidArgumentError("--log and --truth are both required");
  }
  UWB_ASSIGN_OR_RETURN(SampleLog log, ReadSampleLogFile(f.String("log")));
  for (const absl::Status& e : log.line_errors) std::cerr << "skipped: " << e.message() << "\n";
  UWB_ASSIGN_OR_RETURN(Truth truth, ReadTruthJson(f.String("truth")));
  UWB_ASSIGN_OR_RETURN(std::vector<PairEvaluation> pairs, EvaluateAgainstTruth(log.samples, truth));
  std::cout << FormatEvaluation(pairs);
  return absl::OkStatus();
}

// The last non-empty line of a file: `uwbctl ... --json` prints one object per line, and
// `calibrate --wait --json` the job's progress before its result.
absl::StatusOr<std::string> LastJsonObject(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read '", path, "'"));
  std::string line, last;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  }
  return last;
}

// Fixes compared with a truth of another run would report metres of "error" that are only the
// wrong file: every fix must fall within its tag's simulated path (1 s of slack).
absl::Status CheckTimesOverlap(const std::string& path, const v1::GetTrackResponse& track,
                               const Truth& truth) {
  constexpr int64_t kSlackNs = 1'000'000'000;
  std::map<std::string, int> outside, total;
  for (const v1::TagPosition& p : track.positions()) {
    auto it = truth.trajectories.find(p.tag_id());
    if (it == truth.trajectories.end() || it->second.empty()) {
      return absl::FailedPreconditionError(absl::StrCat(
          path, ": tag ", p.tag_id(), " has no path in the truth file (another site's truth?)"));
    }
    ++total[p.tag_id()];
    if (p.time_ns() < it->second.front().time_ns - kSlackNs ||
        p.time_ns() > it->second.back().time_ns + kSlackNs) {
      ++outside[p.tag_id()];
    }
  }
  for (const auto& [tag, n] : outside) {
    const auto& path_points = truth.trajectories.at(tag);
    return absl::FailedPreconditionError(absl::StrCat(
        path, ": ", n, " of ", total[tag], " fixes of ", tag,
        " lie outside the truth's time span (", client::FormatTimeNs(path_points.front().time_ns),
        " to ", client::FormatTimeNs(path_points.back().time_ns),
        "): the truth is of another run; compare fixes with the truth of the log they came from"));
  }
  return absl::OkStatus();
}

// How far a calibration's delays are from the truth: `uwbctl calibration show ID --json` files.
absl::Status RunCheckDelays(const std::vector<std::string>& args) {
  FlagSet f({{"truth", "", "ground-truth JSON written by uwb-sim (required)"},
             {"help", "", "show the flags", true}});
  UWB_RETURN_IF_ERROR(f.Parse(args));
  if (f.Bool("help") || f.String("truth").empty() || f.positional().empty()) {
    (f.Bool("help") ? std::cout : std::cerr)
        << "usage: uwb-sim check-delays --truth t.json JOB.json...\n"
           "  JOB.json: the output of `uwbctl calibration show ID --json` (or of calibrate "
           "--wait --json: its last line)\n"
        << f.Usage();
    return f.Bool("help") ? absl::OkStatus()
                          : absl::InvalidArgumentError("--truth and at least one JOB.json needed");
  }
  absl::StatusOr<Truth> truth = ReadTruthJson(f.String("truth"));
  if (!truth.ok()) return truth.status();
  std::cout << absl::StrFormat("%-8s %-9s %8s %12s %14s %14s\n", "job", "method", "devices",
                               "RMS (ticks)", "max |e| (ticks)", "mean stderr");
  for (const std::string& path : f.positional()) {
    absl::StatusOr<std::string> text = LastJsonObject(path);
    v1::CalibrationJob job;
    if (!text.ok() || !client::FromCliJson(*text, &job).ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": not a calibration job JSON (uwbctl calibration show ID --json)"));
    }
    double sum = 0, worst = 0, stderr_sum = 0;
    int n = 0;
    for (const v1::DeviceDelay& d : job.report().devices()) {
      const TruthDevice* t = truth->Find(d.id());
      if (t == nullptr) continue;
      const double e = d.delay_ticks() - t->delay_ticks;
      sum += e * e;
      worst = std::max(worst, std::abs(e));
      stderr_sum += d.stderr_ticks();
      ++n;
    }
    if (n == 0) return absl::NotFoundError(absl::StrCat(path, ": no device of the truth"));
    const absl::StatusOr<calibration::Method> method = wire::MethodFromProto(job.method());
    std::cout << absl::StrFormat("%-8d %-9s %8d %12.3f %14.3f %14.3f\n", job.job_id(),
                                 method.ok() ? calibration::MethodName(*method) : "-", n,
                                 std::sqrt(sum / n), worst, stderr_sum / n);
  }
  return absl::OkStatus();
}

// How far live fixes are from the truth: `uwbctl positions track TAG --json` files.
absl::Status RunCheckPositions(const std::vector<std::string>& args) {
  FlagSet f({{"truth", "", "ground-truth JSON written by uwb-sim (required)"},
             {"help", "", "show the flags", true}});
  UWB_RETURN_IF_ERROR(f.Parse(args));
  if (f.Bool("help") || f.String("truth").empty() || f.positional().empty()) {
    (f.Bool("help") ? std::cout : std::cerr)
        << "usage: uwb-sim check-positions --truth t.json TRACK.json...\n"
           "  TRACK.json: the output of `uwbctl positions track TAG --json`; its fixes must lie "
           "within the truth's time span\n"
        << f.Usage();
    return f.Bool("help")
               ? absl::OkStatus()
               : absl::InvalidArgumentError("--truth and at least one TRACK.json needed");
  }
  UWB_ASSIGN_OR_RETURN(Truth truth, ReadTruthJson(f.String("truth")));
  // Every file is read and checked before the table starts: a refusal prints no half table.
  std::vector<v1::GetTrackResponse> tracks;
  for (const std::string& path : f.positional()) {
    absl::StatusOr<std::string> text = LastJsonObject(path);
    v1::GetTrackResponse& track = tracks.emplace_back();
    if (!text.ok() || !client::FromCliJson(*text, &track).ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": not a track JSON (uwbctl positions track TAG --json)"));
    }
    UWB_RETURN_IF_ERROR(CheckTimesOverlap(path, track, truth));
  }
  std::cout << absl::StrFormat("%-8s %6s %12s %12s %12s\n", "tag", "fixes", "median (m)", "p95 (m)",
                               "max (m)");
  for (const v1::GetTrackResponse& track : tracks) {
    std::map<std::string, std::vector<double>> errors;
    for (const v1::TagPosition& p : track.positions()) {
      UWB_ASSIGN_OR_RETURN(Eigen::Vector3d at, truth.PositionAt(p.tag_id(), p.time_ns()));
      const Eigen::Vector3d fix(p.position().x_m(), p.position().y_m(), p.position().z_m());
      errors[p.tag_id()].push_back((fix - at).norm());
    }
    for (auto& [tag, e] : errors) {
      std::sort(e.begin(), e.end());
      std::cout << absl::StrFormat("%-8s %6d %12.3f %12.3f %12.3f\n", tag, e.size(),
                                   e[e.size() / 2], e[e.size() * 95 / 100], e.back());
    }
  }
  return absl::OkStatus();
}

int Main(int argc, char** argv) {
  if (argc >= 2 && std::string(argv[1]) == "--version") {
    std::cout << VersionText("uwb-sim") << "\n";
    return 0;
  }
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" ||
      std::string(argv[1]) == "help") {
    (argc < 2 ? std::cerr : std::cout) << kUsage << "\n";
    return argc < 2 ? 2 : 0;
  }
  const std::string command = argv[1];
  const std::vector<std::string> args(argv + 2, argv + argc);
  absl::Status status;
  if (command == "jig" || command == "site" || command == "gateway") {
    status = RunScenario(command, args);
  } else if (command == "evaluate") {
    status = RunEvaluate(args);
  } else if (command == "check-delays") {
    status = RunCheckDelays(args);
  } else if (command == "check-positions") {
    status = RunCheckPositions(args);
  } else {
    std::cerr << "uwb-sim: unknown command '" << command << "'\n" << kUsage << "\n";
    return 2;
  }
  if (!status.ok()) {
    std::cerr << "uwb-sim " << command << ": " << status.message() << "\n";
    // uwbctl's rule: 2 usage, 3 partial, 1 any other failure.
    if (status.GetPayload("uwb-sim/partial").has_value()) return 3;
    return status.code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
  }
  return 0;
}

}  // namespace
}  // namespace uwb::sim

int main(int argc, char** argv) { return uwb::sim::Main(argc, argv); }
