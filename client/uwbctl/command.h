// What every uwbctl command gets: the connection (from --server, --token / --token-file /
// $UWB_TOKEN, --tls-ca), the --json switch, the parsed flags and positional words. Commands
// print their result to stdout and return a status; main turns it into a message and the exit
// code (README "Scripting uwbctl"): 0 ok, 1 failed at run time (the server's answer, an
// unreachable server, a failed job, an unreadable file), 2 usage (nothing was done), 3 partial
// (done, but some input was rejected).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/cli_json.h"
#include "client/connection.h"
#include "google/protobuf/message.h"
#include "grpcpp/support/status.h"
#include "server/util/flags.h"

namespace uwb::uwbctl {

struct Context {
  client::Connection connection;
  bool json = false;
  const FlagSet* flags = nullptr;
  std::vector<std::string> words;  // positional arguments after the command
};

struct Command {
  std::string name;   // "devices add"
  std::string usage;  // "ID --role anchor|tag [--position X,Y[,Z]]"
  std::string help;
  std::vector<FlagSpec> flags;  // besides the global ones
  absl::Status (*run)(const Context&);
};

std::vector<Command> FleetCommands();
std::vector<Command> IngestCommands();
std::vector<Command> CalibrationCommands();
std::vector<Command> PositionCommands();
std::vector<Command> BackupCommands();
std::vector<Command> ZoneCommands();  // zones_commands.cc

// A stub of `Service` on the connection's channel (e.g. MakeStub<v1::Fleet>(c)).
template <typename Service>
absl::StatusOr<std::unique_ptr<typename Service::Stub>> MakeStub(const Context& c) {
  absl::StatusOr<std::shared_ptr<grpc::Channel>> channel = client::MakeChannel(c.connection);
  if (!channel.ok()) return channel.status();
  return Service::NewStub(*channel);
}

// The server's answer (or gRPC's, for an unreachable server) as a status marked as coming
// from there: exit 1 and "server: CODE: message", never a usage error. OK stays OK.
absl::Status ServerError(const grpc::Status& status);
absl::Status ServerError(const absl::Status& status);
// Done, but some input was rejected: exit 3; the message says what (the counts are printed).
absl::Status PartialError(const std::string& message);

// Prints a protobuf message as one line of JSON (client/cli_json.h) and a newline.
void PrintJson(const google::protobuf::Message& message);
using client::JsonQuote;

// The start of a sample window from --from (Unix ns or RFC 3339) or --since (a duration).
absl::StatusOr<int64_t> WindowStart(const Context& c);

// Natural order of ids: digit runs compare as numbers ("A2" < "A10" < "B1").
bool NaturalLess(const std::string& a, const std::string& b);

}  // namespace uwb::uwbctl
