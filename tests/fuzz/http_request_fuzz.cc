// The HTTP edge's handling of what a client sends, below the transport: the request target
// (path and query, percent-decoded), the query parameters each route checks and parses, the
// Authorization header check, and a JSON body into each message a route takes. Input: the target
// on the first line, header lines up to an empty line, then the body. Invariants: every error is
// INVALID_ARGUMENT with a valid UTF-8 message that echoes no control byte; a decoded path holds
// no NUL; an accepted Authorization value is printable ASCII; a parsed integer lies in the range
// asked for; a body that parses prints as valid UTF-8 JSON that parses again.
#include <cstdint>
#include <string>
#include <string_view>

#include "server/core/printable.h"
#include "server/edge/auth.h"
#include "server/http/json.h"
#include "server/http/message.h"
#include "server/http/query_params.h"
#include "server/http/reply.h"
#include "tests/fuzz/fuzz_check.h"
#include "uwb/v1/calibration.pb.h"
#include "uwb/v1/fleet.pb.h"
#include "uwb/v1/zones.pb.h"

namespace {

void CheckError(const absl::Status& s, const char* what) {
  const std::string message(s.message());
  FUZZ_CHECK(s.code() == absl::StatusCode::kInvalidArgument, "%s: code %d: %s", what,
             static_cast<int>(s.code()), message.c_str());
  FUZZ_CHECK(uwb::IsValidUtf8(message), "%s: error not UTF-8", what);
  for (const char c : message) {
    FUZZ_CHECK(static_cast<unsigned char>(c) >= 0x20 && c != 0x7f, "%s: control byte echoed", what);
  }
}

void CheckBody(const std::string& body, google::protobuf::Message&& message) {
  const absl::Status parsed = uwb::http::ParseMessageJson(body, &message);
  if (!parsed.ok()) {
    FUZZ_CHECK(uwb::IsValidUtf8(std::string(parsed.message())), "body error not UTF-8");
    return;
  }
  const std::string printed = uwb::http::MessageJson(message);
  FUZZ_CHECK(uwb::IsValidUtf8(printed), "printed JSON not UTF-8");
  std::unique_ptr<google::protobuf::Message> again(message.New());
  const absl::Status reparsed = uwb::http::ParseMessageJson(printed, again.get());
  FUZZ_CHECK(reparsed.ok(), "printed JSON does not parse again: %s",
             std::string(reparsed.message()).c_str());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  const size_t line = input.find('\n');
  uwb::http::Request req;
  req.method = "GET";
  req.target = std::string(input.substr(0, line));
  std::string_view rest = line == std::string_view::npos ? "" : input.substr(line + 1);
  while (!rest.empty()) {
    const size_t end = rest.find('\n');
    const std::string_view header = rest.substr(0, end);
    rest = end == std::string_view::npos ? "" : rest.substr(end + 1);
    if (header.empty()) break;
    const size_t colon = header.find(':');
    req.headers.emplace_back(
        std::string(header.substr(0, colon)),
        colon == std::string_view::npos ? "" : std::string(header.substr(colon + 1)));
  }
  req.body = std::string(rest);

  absl::StatusOr<uwb::http::Target> target = uwb::http::ParseTarget(req.target);
  if (!target.ok()) {
    CheckError(target.status(), "target");
  } else {
    FUZZ_CHECK(target->path.find('\0') == std::string::npos, "NUL in a decoded path");
    FUZZ_CHECK(!target->path.empty() && target->path[0] == '/', "path without its slash");
    req.path = target->path;
    req.params = target->params;
    if (absl::Status s =
            uwb::http::CheckParams(req, {"limit", "from", "page_token", "tag_id"}, {"tag_id"});
        !s.ok()) {
      CheckError(s, "params");
    }
    for (const auto& [name, value] : req.params) {
      absl::StatusOr<int64_t> n = uwb::http::ParseIntParam(name, value, 0, 1000);
      if (n.ok()) {
        FUZZ_CHECK(*n >= 0 && *n <= 1000, "integer %lld out of range", static_cast<long long>(*n));
      } else {
        CheckError(n.status(), "integer");
      }
      if (absl::StatusOr<int64_t> t = uwb::http::ParseTimeParam(name, value); !t.ok()) {
        CheckError(t.status(), "time");
      }
    }
  }
  for (const auto& [name, value] : req.headers) {
    if (uwb::edge::CheckAuthorizationBytes(value).ok()) {
      for (const char c : value) {
        FUZZ_CHECK(c >= 0x20 && c <= 0x7e, "an Authorization byte 0x%02x accepted",
                   static_cast<unsigned char>(c));
      }
    }
  }
  CheckBody(req.body, uwb::v1::Device());
  CheckBody(req.body, uwb::v1::Zone());
  CheckBody(req.body, uwb::v1::Gateway());
  CheckBody(req.body, uwb::v1::StartCalibrationRequest());
  return 0;
}
