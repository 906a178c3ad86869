// Writing HTTP responses of the API (JSON bodies, errors with their matching status) and reading
// what every route checks (the Authorization header, accepted query parameters). Thread-safe.
#pragma once

#include <initializer_list>
#include <string>

#include "absl/status/status.h"
#include "httplib.h"

namespace uwb::http {

void ReplyJson(httplib::Response& res, int status, const std::string& json);
// {"code", "message"} with HttpStatusOf(code); 401 also says how to authenticate.
void ReplyError(httplib::Response& res, const absl::Status& status);

// The Authorization header, or null when absent.
const std::string* AuthorizationOf(const httplib::Request& req, std::string& storage);

// INVALID_ARGUMENT naming the first query parameter not in `accepted` (a typo such as `form=`
// must not silently mean "no filter"), or given twice unless it is `repeatable` (a list).
absl::Status CheckParams(const httplib::Request& req, std::initializer_list<const char*> accepted,
                         std::initializer_list<const char*> repeatable = {});

// The peer as "ip:port", for logs.
std::string PeerOf(const httplib::Request& req);

}  // namespace uwb::http
