// Writing HTTP responses of the API (JSON bodies, errors with their matching status) and reading
// what every route checks (the Authorization header, accepted query parameters). Thread-safe.
#pragma once

#include <initializer_list>
#include <string>

#include "absl/status/status.h"
#include "server/http/message.h"

namespace uwb::http {

void ReplyJson(Response& res, int status, const std::string& json);
// {"code", "message"} with HttpStatusOf(code); 401 also says how to authenticate.
void ReplyError(Response& res, const absl::Status& status);

// The Authorization header, or null when absent.
const std::string* AuthorizationOf(const Request& req, std::string& storage);

// INVALID_ARGUMENT naming the first query parameter not in `accepted` (a typo such as `form=`
// must not silently mean "no filter"), or given twice unless it is `repeatable` (a list).
absl::Status CheckParams(const Request& req, std::initializer_list<const char*> accepted,
                         std::initializer_list<const char*> repeatable = {});

// The peer as "ip:port", for logs.
std::string PeerOf(const Request& req);

}  // namespace uwb::http
