#include "server/http/message.h"

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "server/core/printable.h"

namespace uwb::http {
namespace {

const std::pair<std::string, std::string>* Find(const Fields& fields, std::string_view name,
                                                bool ignore_case, size_t k = 0) {
  for (const auto& field : fields) {
    const bool same = ignore_case ? absl::EqualsIgnoreCase(
                                        field.first, absl::string_view(name.data(), name.size()))
                                  : field.first == name;
    if (same && k-- == 0) return &field;
  }
  return nullptr;
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// `text` with its %XX escapes decoded (and '+' as a space in a query).
absl::StatusOr<std::string> Decode(std::string_view text, bool plus_is_space, const char* what) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '+' && plus_is_space) {
      out += ' ';
    } else if (c != '%') {
      out += c;
    } else {
      const bool complete = i + 2 < text.size();
      const int high = complete ? HexValue(text[i + 1]) : -1;
      const int low = complete ? HexValue(text[i + 2]) : -1;
      if (high < 0 || low < 0 || (high == 0 && low == 0)) {
        return absl::InvalidArgumentError(
            absl::StrCat("the request's ", what, " has a malformed percent escape at '",
                         Printable(text.substr(i, 3)), "'; use %XX with two hex digits, not %00"));
      }
      out += static_cast<char>(high * 16 + low);
      i += 2;
    }
  }
  return out;
}

}  // namespace

bool Request::has_header(std::string_view name) const {
  return Find(headers, name, true) != nullptr;
}

std::string Request::get_header_value(std::string_view name) const {
  const auto* field = Find(headers, name, true);
  return field == nullptr ? std::string() : field->second;
}

bool Request::has_param(std::string_view name) const { return Find(params, name, false); }

size_t Request::get_param_value_count(std::string_view name) const {
  size_t count = 0;
  for (const auto& field : params) count += field.first == name ? 1 : 0;
  return count;
}

std::string Request::get_param_value(std::string_view name, size_t k) const {
  const auto* field = Find(params, name, false, k);
  return field == nullptr ? std::string() : field->second;
}

void Response::set_header(std::string name, std::string value) {
  headers.emplace_back(std::move(name), std::move(value));
}

void Response::set_content(std::string text, std::string type) {
  body = std::move(text);
  content_type = std::move(type);
}

void Response::set_redirect(const std::string& location, int redirect_status) {
  status = redirect_status;
  set_header("Location", location);
}

bool Response::has_header(std::string_view name) const {
  return Find(headers, name, true) != nullptr;
}

absl::StatusOr<Target> ParseTarget(std::string_view target) {
  if (target.empty() || target[0] != '/') {
    return absl::InvalidArgumentError(
        absl::StrCat("the request target '", Printable(target.substr(0, 64)),
                     "' is not a path; this server takes origin-form targets such as /api/v1/..."));
  }
  // Spaces and control bytes end a request line; a parser that let one through must not pass it
  // on either (it would reach ids and logs).
  for (const char c : target) {
    if (static_cast<unsigned char>(c) <= 0x20 || c == 0x7f) {
      return absl::InvalidArgumentError(
          absl::StrCat("the request target '", Printable(target.substr(0, 64)),
                       "' holds a space or control byte; escape it (%XX)"));
    }
  }
  const size_t question = target.find('?');
  Target out;
  absl::StatusOr<std::string> path = Decode(target.substr(0, question), false, "path");
  if (!path.ok()) return path.status();
  out.path = *std::move(path);
  // Ids and values become protobuf strings, which must be UTF-8 (protobuf would log an error
  // per request and the call would fail as INTERNAL): refused here, naming the part.
  if (!IsValidUtf8(out.path)) {
    return absl::InvalidArgumentError(absl::StrCat("the request's path '", Printable(out.path),
                                                   "' is not UTF-8 once its escapes are decoded"));
  }
  if (question == std::string_view::npos) return out;
  for (absl::string_view field :
       absl::StrSplit(absl::string_view(target.data(), target.size()).substr(question + 1), '&',
                      absl::SkipEmpty())) {
    const size_t equals = field.find('=');
    absl::StatusOr<std::string> name =
        Decode(std::string_view(field.data(), std::min(equals, field.size())), true, "query");
    if (!name.ok()) return name.status();
    std::string value;
    if (equals != absl::string_view::npos) {
      absl::StatusOr<std::string> v = Decode(
          std::string_view(field.data() + equals + 1, field.size() - equals - 1), true, "query");
      if (!v.ok()) return v.status();
      value = *std::move(v);
    }
    if (!IsValidUtf8(*name) || !IsValidUtf8(value)) {
      return absl::InvalidArgumentError(
          absl::StrCat("query parameter '", Printable(*name), "=", Printable(value),
                       "' is not UTF-8 once its escapes are decoded"));
    }
    out.params.emplace_back(*std::move(name), std::move(value));
  }
  return out;
}

}  // namespace uwb::http
