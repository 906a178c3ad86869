// uwbctl: the operator's command line for a uwb-server.
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/cli_time.h"
#include "client/uwbctl/command.h"
#include "server/wire/status.h"

namespace uwb::uwbctl {

constexpr char kServerPayload[] = "uwbctl/server";
constexpr char kPartialPayload[] = "uwbctl/partial";

void PrintJson(const google::protobuf::Message& message) {
  std::cout << client::ToCliJson(message) << "\n";
}

absl::Status ServerError(const absl::Status& status) {
  if (status.ok()) return status;
  absl::Status marked = status;
  marked.SetPayload(kServerPayload, absl::Cord("1"));
  return marked;
}

absl::Status ServerError(const grpc::Status& status) {
  return ServerError(wire::FromGrpcStatus(status));
}

absl::Status PartialError(const std::string& message) {
  absl::Status s = absl::DataLossError(message);
  s.SetPayload(kPartialPayload, absl::Cord("1"));
  return s;
}

absl::StatusOr<int64_t> WindowStart(const Context& c) {
  if (c.flags->Given("since") && c.flags->Given("from")) {
    return absl::InvalidArgumentError("give --from or --since, not both");
  }
  if (c.flags->Given("since")) {
    const int64_t now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                            std::chrono::system_clock::now().time_since_epoch())
                            .count();
    return client::ParseAgoNs("--since", c.flags->String("since"), now);
  }
  return client::ParseTimeNs("--from", c.flags->String("from"));
}

bool NaturalLess(const std::string& a, const std::string& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) &&
        std::isdigit(static_cast<unsigned char>(b[j]))) {
      size_t ei = i, ej = j;
      while (ei < a.size() && std::isdigit(static_cast<unsigned char>(a[ei]))) ++ei;
      while (ej < b.size() && std::isdigit(static_cast<unsigned char>(b[ej]))) ++ej;
      // Compare the runs as numbers without converting: skip leading zeros, longer is larger.
      size_t zi = i, zj = j;
      while (zi + 1 < ei && a[zi] == '0') ++zi;
      while (zj + 1 < ej && b[zj] == '0') ++zj;
      const std::string_view ra(a.data() + zi, ei - zi), rb(b.data() + zj, ej - zj);
      if (ra.size() != rb.size()) return ra.size() < rb.size();
      if (ra != rb) return ra < rb;
      i = ei;
      j = ej;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

namespace {

std::vector<FlagSpec> GlobalFlags() {
  return {
      {"server", "127.0.0.1:50051", "uwb-server address, host:port"},
      {"token", "", "bearer token (default: $UWB_TOKEN)"},
      {"token-file", "", "read the bearer token from this file (keeps it out of shell history)"},
      {"json", "", "print JSON (one object per line; errors as JSON on stderr)", true},
      {"tls-ca", "", "PEM CA bundle: connect with TLS"},
      {"tls-server-name", "", "name expected in the server's certificate"},
      {"version", "", "print the version and git revision", true},
      {"help", "", "show usage (also -h)", true}};
}

// "devices" for "devices add"; "" for one-word commands.
std::string Group(const Command& c) {
  const size_t space = c.name.find(' ');
  return space == std::string::npos ? "" : c.name.substr(0, space);
}

std::string CommandLines(const std::vector<Command>& commands, const std::string& group) {
  std::string out;
  for (const Command& c : commands) {
    if (!group.empty() && Group(c) != group && c.name != group) continue;
    absl::StrAppend(&out, "  ", c.name, " ", c.usage, "\n      ", c.help, "\n");
  }
  return out;
}

std::string Usage(const std::vector<Command>& commands) {
  return absl::StrCat("usage: uwbctl COMMAND [flags]\ncommands:\n", CommandLines(commands, ""),
                      "global flags (before or after the command):\n",
                      FlagSet(GlobalFlags()).Usage(),
                      "run 'uwbctl COMMAND --help' for a command's flags; exit codes: 0 ok, 1 "
                      "failed, 2 usage, 3 partial (README: Scripting uwbctl)\n");
}

// The error line: plain words for local problems, the gRPC code for the server's answers; with
// --json a JSON object on stderr. Returns the exit code.
int Fail(const std::string& where, const absl::Status& status, bool json,
         const client::Connection* connection) {
  const bool from_server = status.GetPayload(kServerPayload).has_value();
  const bool partial = status.GetPayload(kPartialPayload).has_value();
  const int code = partial                                                               ? 3
                   : !from_server && status.code() == absl::StatusCode::kInvalidArgument ? 2
                                                                                         : 1;
  std::string message(status.message());
  if (from_server && status.code() == absl::StatusCode::kUnavailable && connection != nullptr) {
    if (message.find("Connection refused") != std::string::npos) {
      absl::StrAppend(&message, " (nothing listens at ", connection->server,
                      ": is uwb-server running there, and is --server right?)");
    } else if (connection->tls_ca_path.empty() &&
               message.find("failed to connect") != std::string::npos) {
      // A plaintext client at a TLS port sees its connection closed, nothing more.
      absl::StrAppend(&message, " (if ", connection->server,
                      " uses TLS, pass --tls-ca CA.pem, and --tls-server-name NAME if its "
                      "certificate names another host)");
    }
  }
  if (json) {
    std::cerr << absl::StrFormat(
        "{\"code\":%s,\"message\":%s,\"exit_code\":%d}\n",
        JsonQuote(partial ? "PARTIAL" : absl::StatusCodeToString(status.code())),
        JsonQuote(absl::StrCat(where, ": ", message)), code);
  } else if (from_server) {
    std::cerr << where << ": server: " << absl::StatusCodeToString(status.code()) << ": " << message
              << "\n";
  } else {
    std::cerr << where << ": " << message << "\n";
  }
  return code;
}

int Main(int argc, char** argv) {
  std::vector<Command> commands = FleetCommands();
  for (Command& c : IngestCommands()) commands.push_back(std::move(c));
  for (Command& c : CalibrationCommands()) commands.push_back(std::move(c));
  for (Command& c : PositionCommands()) commands.push_back(std::move(c));
  for (Command& c : BackupCommands()) commands.push_back(std::move(c));
  for (Command& c : ZoneCommands()) commands.push_back(std::move(c));
  const std::vector<std::string> all(argv + 1, argv + argc);
  const bool json = std::find(all.begin(), all.end(), "--json") != all.end();
  const auto asks = [](const std::string& a) { return a == "--help" || a == "-h"; };
  // Global flags may come before the command ("uwbctl --server X health"): set them aside.
  std::vector<std::string> leading, args;
  const std::vector<FlagSpec> globals = GlobalFlags();
  int k = 1;
  for (; k < argc && (std::string(argv[k]).rfind("--", 0) == 0 || asks(argv[k])); ++k) {
    const std::string flag = argv[k];
    leading.push_back(flag);
    const bool takes_value = flag.find('=') == std::string::npos &&
                             std::any_of(globals.begin(), globals.end(), [&](const FlagSpec& g) {
                               return !g.is_bool && "--" + g.name == flag;
                             });
    if (takes_value && k + 1 < argc) leading.push_back(argv[++k]);
  }
  args.assign(argv + k, argv + argc);

  // The longest command name that prefixes the arguments ("devices add" before "devices").
  const Command* command = nullptr;
  size_t words = 0;
  for (const Command& c : commands) {
    std::vector<std::string> name = absl::StrSplit(c.name, ' ');
    if (name.size() <= args.size() && std::equal(name.begin(), name.end(), args.begin()) &&
        name.size() > words) {
      command = &c;
      words = name.size();
    }
  }
  if (command == nullptr) {
    if (std::find(leading.begin(), leading.end(), "--version") != leading.end()) {
      std::cout << VersionText("uwbctl") << "\n";
      return 0;
    }
    std::set<std::string> groups;
    for (const Command& c : commands) groups.insert(Group(c));
    // "uwbctl calibration", "uwbctl devices --help", "uwbctl help devices": that group's list.
    std::vector<std::string> rest = args;
    if (!rest.empty() && rest[0] == "help") rest.erase(rest.begin());
    if (!rest.empty() && groups.count(rest[0]) > 0) {
      const bool help = std::all_of(rest.begin() + 1, rest.end(), asks);
      if (!help) {
        std::cerr << "uwbctl " << rest[0] << ": unknown subcommand '" << rest[1] << "'\n";
      }
      (help ? std::cout : std::cerr) << "usage: uwbctl " << rest[0] << " SUBCOMMAND [flags]\n"
                                     << CommandLines(commands, rest[0]) << "run 'uwbctl " << rest[0]
                                     << " SUBCOMMAND --help' for its flags\n";
      return help ? 0 : 2;
    }
    const bool asked =
        (!args.empty() && args[0] == "help") || std::any_of(leading.begin(), leading.end(), asks);
    if (asked) {
      std::cout << Usage(commands);
      return 0;
    }
    if (args.empty() && !json) {
      std::cerr << "uwbctl: no command given\n" << Usage(commands);
      return 2;
    }
    return Fail("uwbctl",
                absl::InvalidArgumentError(
                    args.empty() ? "no command given; run 'uwbctl --help' for the list"
                                 : absl::StrCat("unknown command '", args[0],
                                                "'; run 'uwbctl --help' for the list of commands")),
                json, nullptr);
  }
  const std::string where = "uwbctl " + command->name;
  std::vector<FlagSpec> specs = GlobalFlags();
  specs.insert(specs.end(), command->flags.begin(), command->flags.end());
  FlagSet flags(specs);
  leading.insert(leading.end(), args.begin() + words, args.end());
  if (absl::Status s = flags.Parse(leading); !s.ok()) return Fail(where, s, json, nullptr);
  if (flags.Bool("help")) {
    std::cout << "usage: uwbctl " << command->name << " " << command->usage << "\n"
              << command->help << "\n"
              << flags.Usage();
    if (Group(*command).empty() &&
        CommandLines(commands, command->name).size() > CommandLines({*command}, "").size()) {
      std::cout << "subcommands:\n" << CommandLines(commands, command->name);
    }
    return 0;
  }
  if (flags.Bool("version")) {
    std::cout << VersionText("uwbctl") << "\n";
    return 0;
  }
  Context context;
  context.connection.server = flags.String("server");
  context.connection.token = flags.String("token");
  if (flags.Given("token-file")) {
    if (flags.Given("token")) {
      return Fail(where, absl::InvalidArgumentError("give --token or --token-file, not both"), json,
                  nullptr);
    }
    std::string warning;
    absl::StatusOr<std::string> token = client::ReadTokenFile(flags.String("token-file"), &warning);
    if (!token.ok()) return Fail(where, token.status(), json, nullptr);
    if (!warning.empty()) std::cerr << "uwbctl: warning: " << warning << "\n";
    context.connection.token = *token;
  }
  if (context.connection.token.empty() && std::getenv("UWB_TOKEN") != nullptr) {
    context.connection.token = std::getenv("UWB_TOKEN");
  }
  if (absl::Status bytes = client::CheckTokenBytes(context.connection.token, "--token");
      !bytes.ok()) {
    return Fail(where, bytes, json, nullptr);
  }
  context.connection.tls_ca_path = flags.String("tls-ca");
  context.connection.tls_server_name = flags.String("tls-server-name");
  context.json = flags.Bool("json");
  context.flags = &flags;
  context.words = flags.positional();
  const absl::Status status = command->run(context);
  if (!status.ok()) return Fail(where, status, context.json, &context.connection);
  return 0;
}

}  // namespace
}  // namespace uwb::uwbctl

int main(int argc, char** argv) { return uwb::uwbctl::Main(argc, argv); }
