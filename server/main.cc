// uwb-server: the positioning server. Listens for gateways (Ingest), operators (Fleet) and
// viewers; stores everything in one SQLite file. SIGTERM/SIGINT drain in-flight batches. Every
// flag can also be given as a UWB_* environment variable (containers); flags win.
#include <malloc.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <optional>
#include <thread>

#include "absl/strings/str_cat.h"
#include "google/protobuf/stubs/logging.h"
#include "grpc/support/log.h"
#include "server/core/status_macros.h"
#include "server/edge/listen_address.h"
#include "server/http/http_server.h"
#include "server/mqtt/options.h"
#include "server/mqtt/topics.h"
#include "server/util/flags.h"
#include "server/util/log.h"
#include "server/util/rate_limiter.h"
#include "server/uwb_server.h"

namespace uwb {
namespace {

constexpr char kEnvPrefix[] = "UWB_";

std::vector<FlagSpec> Specs() {
  return {
      {"listen", "127.0.0.1:50051",
       "address to listen on: host:port or [ipv6]:port, port 0..65535; 0.0.0.0:50051 for all "
       "interfaces (with TLS or --allow-insecure-remote)"},
      {"allow-insecure-remote", "",
       "allow plaintext (no TLS) on a non-loopback --listen address (trusted networks only)", true},
      {"http-listen", "",
       "HTTP/JSON API, push feed and /metrics on host:port (off when empty); loopback unless "
       "TLS (--tls-cert/--tls-key, shared with gRPC) or --allow-insecure-remote"},
      {"http-max-feed-clients", "100",
       "push feed (SSE) clients at once; each holds one thread of its own"},
      {"http-max-connections", "512",
       "HTTP connections open at once; one more is refused (503) and counted"},
      {"http-max-connections-per-client", "128",
       "HTTP connections open at once from one client address (one client cannot take them "
       "all)"},
      {"http-header-timeout-s", "10",
       "seconds a connection may take from its first byte to the end of a request head (slow "
       "clients are dropped)"},
      {"http-body-timeout-s", "30", "seconds a request body may take to arrive"},
      {"http-floor-plan", "",
       "PNG, JPEG or SVG image the live map draws under the site (read at start, <= 16 MiB)"},
      {"http-floor-plan-origin", "0,0",
       "X,Y: site coordinates, metres, of the floor plan image's top-left corner"},
      {"http-floor-plan-scale", "",
       "metres per floor plan pixel (required with --http-floor-plan)"},
      {"db", "./data/uwb.db", "SQLite database file (created with its folder if missing)"},
      {"durability", "full",
       "full: an acked batch survives power loss; normal: survives a process crash"},
      {"tls-cert", "", "PEM certificate chain; with --tls-key enables TLS"},
      {"tls-key", "", "PEM private key"},
      {"auth-tokens", "", "token file: lines 'ROLE TOKEN [NAME]', ROLE gateway|operator|viewer"},
      {"insecure-no-auth", "", "accept every call without a token (demo only)", true},
      {"unknown-devices", "accept",
       "samples of unregistered devices: accept (store them) or reject"},
      {"max-message-mb", "4", "largest accepted request message, MiB"},
      {"max-in-flight-samples", "32768",
       "samples per ingest stream awaiting commit before reading pauses"},
      {"stream-idle-timeout-s", "600",
       "close an ingest stream that sends no batch for this long (0: never)"},
      {"max-streams-gateway", "256", "concurrent streams (ingest, watch) of gateway tokens"},
      {"max-streams-operator", "64", "concurrent streams of operator tokens"},
      {"max-streams-viewer", "256", "concurrent streams (watchers) of viewer tokens"},
      {"max-streams-per-client", "64",
       "concurrent streams of one token (without tokens: of one peer address)"},
      {"keepalive-s", "30",
       "ping idle connections this often; a peer silent 10 s more is dropped (0: off)"},
      {"calibration-workers", "1", "calibration jobs running at once"},
      {"calibration-threads", "1", "threads per job for the paper method's per-pair searches"},
      {"retention-days", "0", "delete samples older than this many days (0 keeps all)"},
      {"tag-height-m", "0",
       "site default tag height, metres (a tag's registry metadata tag_height_m wins)"},
      {"tag-height-sigma-m", "0",
       "its uncertainty; > 0 makes it a soft constraint when anchor heights span too little"},
      {"range-sigma-m", "0.023", "line-of-sight ranging noise the fix checks test against, m"},
      {"site-margin-m", "1", "fixes farther outside the anchors' box are marked OUTSIDE_SITE"},
      {"no-fix-checks", "", "publish the plain least-squares fix without the checks", true},
      {"tracking-filter", "",
       "serve a per-tag tracking filter's estimate (position, velocity, sigma) beside each fix",
       true},
      {"zone-hysteresis-m", "0.3",
       "zone events: enter when this far inside a zone, exit when this far outside, metres"},
      {"zone-min-dwell-ms", "1000",
       "zone events: a tag must stay beyond the hysteresis margin this long before it fires"},
      {"epoch-deadline-ms", "100",
       "a tag's ranging round not complete this long after its first exchange arrived is solved "
       "with the anchors it has"},
      {"positions-stats-log-s", "60",
       "how often the live tracker's counters are logged (event=positions.stats); 0: never"},
      {"max-db-mb", "0",
       "largest size of the database file, MiB (0: no limit); past it ingest fails as on a full "
       "disk and health is NOT_SERVING"},
      {"mqtt-url", "",
       "publish positions to this MQTT broker: mqtt://host[:port] or mqtts://host[:port] "
       "(TLS); empty: off"},
      {"mqtt-prefix", "uwb", "topic prefix, one or more levels: <prefix>/<site>/..."},
      {"mqtt-site", "site", "this server's site name, one topic level"},
      {"mqtt-qos", "1", "QoS of zone events, calibration and stats messages: 0, 1 or 2"},
      {"mqtt-location-qos", "0",
       "QoS of tag location messages: 0, 1 or 2 (each is replaced by the tag's next fix)"},
      {"mqtt-retain", "true", "retain each tag's location message (true or false)"},
      {"mqtt-client-id", "", "MQTT client id (default uwb-server-<site>)"},
      {"mqtt-username", "", "broker user name"},
      {"mqtt-password-file", "", "file whose first line is the broker password"},
      {"mqtt-tls-ca", "", "PEM CA file of the broker's certificate (mqtts; default: system CAs)"},
      {"mqtt-tls-cert", "", "PEM client certificate for the broker (with --mqtt-tls-key)"},
      {"mqtt-tls-key", "", "PEM key of --mqtt-tls-cert"},
      {"mqtt-queue", "10000",
       "messages waiting for the broker; beyond it the oldest location is dropped (counted)"},
      {"shutdown-grace-s", "10", "on SIGTERM, how long running calls may finish"},
      {"log-level", "info",
       "debug, info, warn or error (debug adds a line per ingest batch and gRPC's own info)"},
      {"version", "", "print the version and git revision", true},
      {"help", "", "show the flags (also -h)", true},
  };
}

absl::Status MqttFromFlags(const FlagSet& f, ServerConfig& c) {
  const std::string url = f.String("mqtt-url");
  if (url.empty()) return absl::OkStatus();
  mqtt::MqttOptions& m = c.mqtt.emplace();
  UWB_ASSIGN_OR_RETURN(mqtt::BrokerAddress broker, mqtt::ParseBrokerUrl(f.Origin("mqtt-url"), url));
  m.broker = broker;
  m.prefix = f.String("mqtt-prefix");
  if (auto s = mqtt::ValidateTopicPrefix(f.Origin("mqtt-prefix"), m.prefix); !s.ok()) return s;
  m.site = f.String("mqtt-site");
  if (auto s = mqtt::ValidateTopicLevel(f.Origin("mqtt-site"), m.site); !s.ok()) return s;
  absl::StatusOr<int64_t> qos = f.Int("mqtt-qos", 0, 2);
  absl::StatusOr<int64_t> location_qos = f.Int("mqtt-location-qos", 0, 2);
  absl::StatusOr<int64_t> queue = f.Int("mqtt-queue", 1, 10'000'000);
  for (const absl::Status& s : {qos.status(), location_qos.status(), queue.status()}) {
    if (!s.ok()) return s;
  }
  m.qos = static_cast<int>(*qos);
  m.location_qos = static_cast<int>(*location_qos);
  m.queue_capacity = static_cast<size_t>(*queue);
  const std::string retain = f.String("mqtt-retain");
  if (retain != "true" && retain != "false") {
    return absl::InvalidArgumentError(absl::StrCat(f.Origin("mqtt-retain"), ": '", retain,
                                                   "' is not accepted; use true or false"));
  }
  m.retain = retain == "true";
  m.client_id = f.String("mqtt-client-id");
  m.username = f.String("mqtt-username");
  if (const std::string file = f.String("mqtt-password-file"); !file.empty()) {
    bool others_can_read = false;
    absl::StatusOr<std::string> password =
        mqtt::ReadPasswordFile(f.Origin("mqtt-password-file"), file, &others_can_read);
    if (!password.ok()) return password.status();
    m.password = *std::move(password);
    if (others_can_read) {
      Log(LogLevel::kWarning, "server.secret_readable",
          {{"file", file}, {"why", "group or others may read the MQTT password; chmod 600"}});
    }
  }
  m.tls_ca = f.String("mqtt-tls-ca");
  m.tls_cert = f.String("mqtt-tls-cert");
  m.tls_key = f.String("mqtt-tls-key");
  return mqtt::ValidateOptions(m);
}

// The live map's floor plan, read now so a bad file is refused before the server starts.
absl::Status SiteFromFlags(const FlagSet& f, http::HttpOptions& h) {
  const std::string path = f.String("http-floor-plan");
  if (path.empty()) {
    for (const char* placement : {"http-floor-plan-origin", "http-floor-plan-scale"}) {
      if (f.Given(placement)) {
        return absl::InvalidArgumentError(
            absl::StrCat(f.Origin(placement), " places a floor plan: give --http-floor-plan"));
      }
    }
    return absl::OkStatus();
  }
  if (h.listen.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        f.Origin("http-floor-plan"), " is drawn by the live map: it needs --http-listen"));
  }
  if (!f.Given("http-floor-plan-scale")) {
    return absl::InvalidArgumentError(absl::StrCat(
        f.Origin("http-floor-plan"), " needs --http-floor-plan-scale: the metres per image pixel"));
  }
  UWB_ASSIGN_OR_RETURN(double scale, f.Double("http-floor-plan-scale", 1e-9, 1e6));
  absl::StatusOr<std::pair<double, double>> origin =
      http::ParseFloorPlanOrigin(f.String("http-floor-plan-origin"));
  if (!origin.ok()) return origin.status();
  UWB_ASSIGN_OR_RETURN(http::FloorPlan plan,
                       http::LoadFloorPlan(path, origin->first, origin->second, scale));
  h.site.floor_plan = std::move(plan);
  return absl::OkStatus();
}

absl::StatusOr<ServerConfig> ConfigFromFlags(const FlagSet& f) {
  ServerConfig c;
  c.listen = f.String("listen");
  // Checked here too (Start checks it again) so a typo is a usage error, exit 2, before the
  // token file or the database is touched.
  if (absl::StatusOr<edge::ListenAddress> a = edge::ParseListenAddress(c.listen); !a.ok()) {
    return a.status();
  }
  c.allow_insecure_remote = f.Bool("allow-insecure-remote");
  c.http.listen = f.String("http-listen");
  UWB_ASSIGN_OR_RETURN(int64_t feed_clients, f.Int("http-max-feed-clients", 1, 10000));
  c.http.feed.max_clients = static_cast<int>(feed_clients);
  UWB_ASSIGN_OR_RETURN(int64_t connections, f.Int("http-max-connections", 1, 100000));
  c.http.limits.max_connections = static_cast<int>(connections);
  UWB_ASSIGN_OR_RETURN(int64_t per_client, f.Int("http-max-connections-per-client", 1, 100000));
  c.http.limits.max_connections_per_client = static_cast<int>(per_client);
  UWB_ASSIGN_OR_RETURN(int64_t header_s, f.Int("http-header-timeout-s", 1, 3600));
  c.http.limits.header_timeout = std::chrono::seconds(header_s);
  UWB_ASSIGN_OR_RETURN(int64_t body_s, f.Int("http-body-timeout-s", 1, 3600));
  c.http.limits.body_timeout = std::chrono::seconds(body_s);
  UWB_RETURN_IF_ERROR(SiteFromFlags(f, c.http));
  c.store.path = f.String("db");
  const std::string durability = f.String("durability");
  if (durability != "full" && durability != "normal") {
    return absl::InvalidArgumentError(absl::StrCat(f.Origin("durability"), ": '", durability,
                                                   "' is not accepted; use full or normal"));
  }
  c.store.durability =
      durability == "full" ? storage::Durability::kFull : storage::Durability::kNormal;
  c.tls_cert_path = f.String("tls-cert");
  c.tls_key_path = f.String("tls-key");
  if (f.Bool("insecure-no-auth") == !f.String("auth-tokens").empty()) {
    return absl::InvalidArgumentError(
        "give exactly one of --auth-tokens FILE (bearer tokens with roles) or "
        "--insecure-no-auth (every call allowed; for demos on a trusted machine)");
  }
  if (!f.Bool("insecure-no-auth")) {
    UWB_ASSIGN_OR_RETURN(edge::Authorizer auth,
                         edge::Authorizer::FromFile(f.String("auth-tokens")));
    c.auth = std::move(auth);
  }
  const std::string unknown = f.String("unknown-devices");
  if (unknown != "accept" && unknown != "reject") {
    return absl::InvalidArgumentError(absl::StrCat(f.Origin("unknown-devices"), ": '", unknown,
                                                   "' is not accepted; use accept or reject"));
  }
  c.ingest.policy.unknown_devices = unknown == "accept" ? ingest::UnknownDevicePolicy::kAccept
                                                        : ingest::UnknownDevicePolicy::kReject;
  absl::StatusOr<int64_t> mb = f.Int("max-message-mb", 1, 1024);
  absl::StatusOr<int64_t> in_flight = f.Int("max-in-flight-samples", 1, 1 << 24);
  absl::StatusOr<int64_t> idle = f.Int("stream-idle-timeout-s", 0, 86400 * 365);
  absl::StatusOr<int64_t> max_gateway = f.Int("max-streams-gateway", 1, 100000);
  absl::StatusOr<int64_t> max_operator = f.Int("max-streams-operator", 1, 100000);
  absl::StatusOr<int64_t> max_viewer = f.Int("max-streams-viewer", 1, 100000);
  absl::StatusOr<int64_t> max_per_client = f.Int("max-streams-per-client", 1, 100000);
  absl::StatusOr<int64_t> keepalive = f.Int("keepalive-s", 0, 86400);
  absl::StatusOr<double> tag_height = f.Double("tag-height-m", -100, 1000);
  absl::StatusOr<double> tag_height_sigma = f.Double("tag-height-sigma-m", 0, 100);
  absl::StatusOr<double> range_sigma = f.Double("range-sigma-m", 0.001, 10);
  absl::StatusOr<double> site_margin = f.Double("site-margin-m", 0, 1000);
  for (const absl::Status& s : {tag_height.status(), tag_height_sigma.status(),
                                range_sigma.status(), site_margin.status()}) {
    if (!s.ok()) return s;
  }
  c.positioning.tag_height_m = *tag_height;
  c.positioning.tag_height_sigma_m = *tag_height_sigma;
  c.positioning.range_sigma_m = *range_sigma;
  c.positioning.site_margin_m = *site_margin;
  c.positioning.check_fixes = !f.Bool("no-fix-checks");
  c.positioning.tracking_filter = f.Bool("tracking-filter");
  absl::StatusOr<double> zone_margin = f.Double("zone-hysteresis-m", 0, 1000);
  absl::StatusOr<int64_t> zone_dwell = f.Int("zone-min-dwell-ms", 0, 86'400'000);
  for (const absl::Status& s : {zone_margin.status(), zone_dwell.status()}) {
    if (!s.ok()) return s;
  }
  c.zones.hysteresis.margin_m = *zone_margin;
  c.zones.hysteresis.min_dwell_ns = *zone_dwell * 1'000'000;
  UWB_ASSIGN_OR_RETURN(int64_t epoch_deadline, f.Int("epoch-deadline-ms", 1, 60'000));
  c.positioning.epoch_deadline = std::chrono::milliseconds(epoch_deadline);
  UWB_ASSIGN_OR_RETURN(int64_t stats_log, f.Int("positions-stats-log-s", 0, 86400));
  c.positioning.stats_log_interval = std::chrono::seconds(stats_log);
  absl::StatusOr<int64_t> max_db_mb = f.Int("max-db-mb", 0, int64_t{1} << 30);
  if (!max_db_mb.ok()) return max_db_mb.status();
  c.store.max_size_bytes = *max_db_mb << 20;
  for (const absl::Status& s : {idle.status(), max_gateway.status(), max_operator.status(),
                                max_viewer.status(), max_per_client.status(), keepalive.status()}) {
    if (!s.ok()) return s;
  }
  c.ingest.idle_timeout = std::chrono::seconds(*idle);
  c.stream_limits.max_gateway_streams = static_cast<int>(*max_gateway);
  c.stream_limits.max_operator_streams = static_cast<int>(*max_operator);
  c.stream_limits.max_viewer_streams = static_cast<int>(*max_viewer);
  c.stream_limits.max_streams_per_client = static_cast<int>(*max_per_client);
  c.keepalive_time = std::chrono::seconds(*keepalive);
  absl::StatusOr<double> retention = f.Double("retention-days", 0, 36500);
  absl::StatusOr<int64_t> workers = f.Int("calibration-workers", 1, 64);
  absl::StatusOr<int64_t> threads = f.Int("calibration-threads", 1, 256);
  for (const absl::Status& s :
       {mb.status(), in_flight.status(), retention.status(), workers.status(), threads.status()}) {
    if (!s.ok()) return s;
  }
  c.max_message_bytes = static_cast<int>(*mb << 20);
  c.ingest.max_in_flight_samples = *in_flight;
  c.store.sample_retention_ns = static_cast<int64_t>(*retention * 86400e9);
  c.jobs.workers = static_cast<int>(*workers);
  c.jobs.engine_threads = static_cast<int>(*threads);
  UWB_RETURN_IF_ERROR(MqttFromFlags(f, c));
  // The HTTP address and TLS pair are checked now too, so a typo is a usage error (exit 2).
  if (absl::Status h = http::CheckHttpOptions(
          c.http, {c.tls_cert_path, c.tls_key_path, c.allow_insecure_remote});
      !h.ok()) {
    return h;
  }
  return c;
}

// gRPC's own log lines (transport errors, TLS handshakes) in the same logfmt stream as ours.
void LogFromGrpc(gpr_log_func_args* args) {
  const LogLevel level = args->severity == GPR_LOG_SEVERITY_ERROR  ? LogLevel::kError
                         : args->severity == GPR_LOG_SEVERITY_INFO ? LogLevel::kInfo
                                                                   : LogLevel::kDebug;
  Log(level, "grpc.log",
      {{"message", args->message}, {"file", absl::StrCat(args->file, ":", args->line)}});
}

// protobuf's own lines (a string field with invalid UTF-8 in a call's message, one per bad
// request a client can send as fast as it likes) in the same stream, at most one a minute with
// the count of those left out.
void LogFromProtobuf(google::protobuf::LogLevel level, const char* file, int line,
                     const std::string& message) {
  static LogRateLimiter limiter(std::chrono::minutes(1));
  const std::optional<int64_t> left_out = limiter.Admit("protobuf");
  if (!left_out && level < google::protobuf::LOGLEVEL_FATAL) return;
  Log(level >= google::protobuf::LOGLEVEL_ERROR ? LogLevel::kError : LogLevel::kWarning,
      "protobuf.log",
      {{"message", message},
       {"file", absl::StrCat(file, ":", line)},
       {"lines_left_out", left_out.value_or(0)}});
}

int Main(int argc, char** argv) {
  FlagSet f(Specs());
  std::vector<std::string> unknown_env;
  absl::Status parsed = f.Parse(std::vector<std::string>(argv + 1, argv + argc));
  if (parsed.ok()) {
    parsed = f.ApplyEnvironment(kEnvPrefix, FlagSet::ProcessEnvironment(), &unknown_env);
  }
  if (!parsed.ok()) {
    std::cerr << "uwb-server: " << parsed.message() << "\n";
    return 2;
  }
  if (f.Bool("help")) {
    std::cout << "usage: uwb-server [flags]\n"
              << "Each flag may also be set by the environment variable in brackets: UWB_ and the "
                 "flag's name\nin upper case with '-' as '_' (UWB_DB=/data/uwb.db, "
                 "UWB_INSECURE_NO_AUTH=true). A flag on the\ncommand line wins over its "
                 "variable; an empty variable counts as unset.\n"
              << f.Usage(kEnvPrefix);
    return 0;
  }
  if (f.Bool("version")) {
    std::cout << VersionText("uwb-server") << "\n";
    return 0;
  }
  absl::StatusOr<LogLevel> level = ParseLogLevel(f.String("log-level"));
  if (!level.ok()) {
    std::cerr << "uwb-server: " << f.Origin("log-level") << ": " << level.status().message()
              << "\n";
    return 2;
  }
  SetMinLogLevel(*level);
  gpr_set_log_function(LogFromGrpc);
  google::protobuf::SetLogHandler(LogFromProtobuf);
  gpr_set_log_verbosity(*level == LogLevel::kDebug ? GPR_LOG_SEVERITY_INFO
                                                   : GPR_LOG_SEVERITY_ERROR);
  for (const std::string& variable : unknown_env) {
    if (variable == "UWB_TOKEN") continue;  // uwbctl's and uwb-sim's, set beside the server
    Log(LogLevel::kWarning, "server.unknown_env",
        {{"variable", variable}, {"why", "names no uwb-server flag; ignored (see --help)"}});
  }
  absl::StatusOr<ServerConfig> config = ConfigFromFlags(f);
  absl::StatusOr<int64_t> grace = f.Int("shutdown-grace-s", 0, 3600);
  if (!config.ok() || !grace.ok()) {
    std::cerr << "uwb-server: " << (config.ok() ? grace.status() : config.status()).message()
              << "\n";
    return 2;
  }

  // Block the stop signals in every thread (gRPC's included) and take them here with sigwait.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  // Raised by the server itself when its database file was removed or replaced under it.
  sigaddset(&stop_signals, SIGUSR1);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  config->on_database_lost = [](const absl::Status&) { kill(getpid(), SIGUSR1); };

  absl::StatusOr<std::unique_ptr<UwbServer>> server = UwbServer::Start(*config);
  if (!server.ok()) {
    Log(LogLevel::kError, "server.start_failed",
        {{"error", std::string(server.status().message())}});
    return 1;
  }
  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  if (signal_number == SIGUSR1) {
    Log(LogLevel::kError, "server.stopping",
        {{"why",
          "the database file was removed or replaced (server.database_lost): a restart "
          "opens what the path names now"}});
  } else {
    Log(LogLevel::kInfo, "server.signal",
        {{"signal", signal_number == SIGTERM ? "SIGTERM" : "SIGINT"}});
  }
  (*server)->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(*grace));
  server->reset();
  return signal_number == SIGUSR1 ? 1 : 0;
}

}  // namespace
}  // namespace uwb

int main(int argc, char** argv) {
  // glibc gives threads heaps of their own (up to 8 per core) and keeps in each what its threads
  // freed: a few large replies on gRPC's and the HTTP edge's many threads left 100 MB resident
  // that one heap per core would have reused (37 MB). Before any thread starts; a
  // MALLOC_ARENA_MAX in the environment wins.
  if (std::getenv("MALLOC_ARENA_MAX") == nullptr) {
    mallopt(M_ARENA_MAX, static_cast<int>(std::max(2u, std::thread::hardware_concurrency())));
  }
  return uwb::Main(argc, argv);
}
