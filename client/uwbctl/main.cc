// uwbctl: the operator's command line for a uwb-server.
#include <algorithm>
#include <cstdlib>
#include <iostream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/uwbctl/command.h"
#include "google/protobuf/util/json_util.h"

namespace uwb::uwbctl {

void PrintJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string json;
  (void)google::protobuf::util::MessageToJsonString(message, &json, options);
  std::cout << json;
}

std::string JsonQuote(const std::string& text) {
  std::string out = "\"";
  for (unsigned char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20) {
      out += absl::StrFormat("\\u%04x", c);
    } else {
      out += static_cast<char>(c);
    }
  }
  return out + "\"";
}

namespace {

std::vector<FlagSpec> GlobalFlags() {
  return {{"server", "127.0.0.1:50051", "uwb-server address, host:port"},
          {"token", "", "bearer token (default: $UWB_TOKEN)"},
          {"json", "", "print JSON instead of tables", true},
          {"tls-ca", "", "PEM CA bundle: connect with TLS"},
          {"tls-server-name", "", "name expected in the server's certificate"},
          {"help", "", "show usage", true}};
}

std::string Usage(const std::vector<Command>& commands) {
  std::string out = "usage: uwbctl COMMAND [flags]\ncommands:\n";
  for (const Command& c : commands) {
    absl::StrAppend(&out, "  ", c.name, " ", c.usage, "\n      ", c.help, "\n");
  }
  absl::StrAppend(&out, "global flags:\n", FlagSet(GlobalFlags()).Usage());
  return out;
}

int Main(int argc, char** argv) {
  std::vector<Command> commands = FleetCommands();
  for (Command& c : IngestCommands()) commands.push_back(std::move(c));
  for (Command& c : CalibrationCommands()) commands.push_back(std::move(c));
  for (Command& c : PositionCommands()) commands.push_back(std::move(c));
  for (Command& c : BackupCommands()) commands.push_back(std::move(c));
  for (Command& c : ZoneCommands()) commands.push_back(std::move(c));
  // Global flags may come before the command ("uwbctl --server X health"): set them aside.
  std::vector<std::string> leading, args;
  const std::vector<FlagSpec> globals = GlobalFlags();
  int k = 1;
  for (; k < argc && std::string(argv[k]).rfind("--", 0) == 0; ++k) {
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
    const bool asked = (!args.empty() && args[0] == "help") ||
                       std::find(leading.begin(), leading.end(), "--help") != leading.end();
    if (!asked && !args.empty()) std::cerr << "uwbctl: unknown command '" << args[0] << "'\n";
    (asked ? std::cout : std::cerr) << Usage(commands);
    return asked ? 0 : 2;
  }
  std::vector<FlagSpec> specs = GlobalFlags();
  specs.insert(specs.end(), command->flags.begin(), command->flags.end());
  FlagSet flags(specs);
  leading.insert(leading.end(), args.begin() + words, args.end());
  if (absl::Status s = flags.Parse(leading); !s.ok()) {
    std::cerr << "uwbctl " << command->name << ": " << s.message() << "\n";
    return 2;
  }
  if (flags.Bool("help")) {
    std::cout << "usage: uwbctl " << command->name << " " << command->usage << "\n"
              << command->help << "\n"
              << flags.Usage();
    return 0;
  }
  Context context;
  context.connection.server = flags.String("server");
  context.connection.token = flags.String("token");
  if (context.connection.token.empty() && std::getenv("UWB_TOKEN") != nullptr) {
    context.connection.token = std::getenv("UWB_TOKEN");
  }
  context.connection.tls_ca_path = flags.String("tls-ca");
  context.connection.tls_server_name = flags.String("tls-server-name");
  context.json = flags.Bool("json");
  context.flags = &flags;
  context.words = flags.positional();
  const absl::Status status = command->run(context);
  if (!status.ok()) {
    std::cerr << "uwbctl " << command->name << ": " << absl::StatusCodeToString(status.code())
              << ": " << status.message() << "\n";
    return status.code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
  }
  return 0;
}

}  // namespace
}  // namespace uwb::uwbctl

int main(int argc, char** argv) { return uwb::uwbctl::Main(argc, argv); }
