// What every uwbctl command gets: the connection (from --server, --token / $UWB_TOKEN,
// --tls-ca), the --json switch, the parsed flags and positional words. Commands print their
// result to stdout and return a status; main turns it into a message and an exit code.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/connection.h"
#include "google/protobuf/message.h"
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

// Prints a protobuf message as JSON (field names as in the .proto).
void PrintJson(const google::protobuf::Message& message);
// A JSON string literal, quotes included, for the few outputs that are not protobuf messages.
std::string JsonQuote(const std::string& text);

}  // namespace uwb::uwbctl
