#include "client/cli_json.h"

#include <charconv>
#include <cmath>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"

namespace uwb::client {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::EnumDescriptor;
using google::protobuf::EnumValueDescriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// "DeviceRole" -> "DEVICE_ROLE_": the prefix protobuf style gives every value of the enum.
std::string EnumPrefix(const EnumDescriptor& e) {
  std::string out;
  for (char c : e.name()) {
    if (absl::ascii_isupper(c) && !out.empty()) out += '_';
    out += absl::ascii_toupper(c);
  }
  return out + "_";
}

// A JSON object held in a string field (calibration::CalibrationJob.parameters).
bool IsJsonObjectString(const FieldDescriptor& f) {
  return f.type() == FieldDescriptor::TYPE_STRING && f.name() == "parameters";
}

std::string Number(double v) {
  if (std::isnan(v)) return "\"NaN\"";
  if (std::isinf(v)) return v > 0 ? "\"Infinity\"" : "\"-Infinity\"";
  char buffer[64];
  auto [end, ec] = std::to_chars(buffer, buffer + sizeof buffer, v);  // shortest round trip
  return std::string(buffer, end);
}

void AppendMessage(const Message& m, std::string& out);

void AppendValue(const Message& m, const FieldDescriptor& f, int index, std::string& out) {
  const Reflection& r = *m.GetReflection();
  const bool rep = f.is_repeated();
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_INT32:
      absl::StrAppend(&out, rep ? r.GetRepeatedInt32(m, &f, index) : r.GetInt32(m, &f));
      break;
    case FieldDescriptor::CPPTYPE_UINT32:
      absl::StrAppend(&out, rep ? r.GetRepeatedUInt32(m, &f, index) : r.GetUInt32(m, &f));
      break;
    case FieldDescriptor::CPPTYPE_INT64:
      absl::StrAppend(&out, "\"", rep ? r.GetRepeatedInt64(m, &f, index) : r.GetInt64(m, &f), "\"");
      break;
    case FieldDescriptor::CPPTYPE_UINT64:
      absl::StrAppend(&out, "\"", rep ? r.GetRepeatedUInt64(m, &f, index) : r.GetUInt64(m, &f),
                      "\"");
      break;
    case FieldDescriptor::CPPTYPE_DOUBLE:
      out += Number(rep ? r.GetRepeatedDouble(m, &f, index) : r.GetDouble(m, &f));
      break;
    case FieldDescriptor::CPPTYPE_FLOAT:
      out += Number(rep ? r.GetRepeatedFloat(m, &f, index) : r.GetFloat(m, &f));
      break;
    case FieldDescriptor::CPPTYPE_BOOL:
      out += (rep ? r.GetRepeatedBool(m, &f, index) : r.GetBool(m, &f)) ? "true" : "false";
      break;
    case FieldDescriptor::CPPTYPE_ENUM: {
      const EnumValueDescriptor* v = rep ? r.GetRepeatedEnum(m, &f, index) : r.GetEnum(m, &f);
      out += JsonQuote(CliEnumWord(*v));
      break;
    }
    case FieldDescriptor::CPPTYPE_STRING: {
      const std::string s = rep ? r.GetRepeatedString(m, &f, index) : r.GetString(m, &f);
      google::protobuf::Struct object;
      if (IsJsonObjectString(f) && !s.empty() &&
          google::protobuf::util::JsonStringToMessage(s, &object).ok()) {
        out += s;  // already JSON (written by the server's own printer)
      } else {
        out += JsonQuote(s);
      }
      break;
    }
    case FieldDescriptor::CPPTYPE_MESSAGE:
      AppendMessage(rep ? r.GetRepeatedMessage(m, &f, index) : r.GetMessage(m, &f), out);
      break;
  }
}

void AppendMessage(const Message& m, std::string& out) {
  const Descriptor& d = *m.GetDescriptor();
  const Reflection& r = *m.GetReflection();
  out += '{';
  bool first = true;
  for (int k = 0; k < d.field_count(); ++k) {
    const FieldDescriptor& f = *d.field(k);
    if (!f.is_repeated() && f.has_presence() && !r.HasField(m, &f)) continue;
    if (!first) out += ',';
    first = false;
    absl::StrAppend(&out, JsonQuote(f.name()), ":");
    if (f.is_map()) {
      // Entries as an object, keys sorted for stable output.
      std::vector<std::pair<std::string, std::string>> entries;
      const FieldDescriptor& key = *f.message_type()->map_key();
      const FieldDescriptor& value = *f.message_type()->map_value();
      for (int i = 0; i < r.FieldSize(m, &f); ++i) {
        const Message& entry = r.GetRepeatedMessage(m, &f, i);
        std::string k_text, v_text;
        AppendValue(entry, key, -1, k_text);
        AppendValue(entry, value, -1, v_text);
        if (k_text.front() != '"') k_text = JsonQuote(k_text);
        entries.emplace_back(k_text, v_text);
      }
      std::sort(entries.begin(), entries.end());
      out += '{';
      for (size_t i = 0; i < entries.size(); ++i) {
        absl::StrAppend(&out, i ? "," : "", entries[i].first, ":", entries[i].second);
      }
      out += '}';
    } else if (f.is_repeated()) {
      out += '[';
      for (int i = 0; i < r.FieldSize(m, &f); ++i) {
        if (i) out += ',';
        AppendValue(m, f, i, out);
      }
      out += ']';
    } else {
      AppendValue(m, f, -1, out);
    }
  }
  out += '}';
}

// FromCliJson's rewrite to protobuf's JSON: CLI enum words to full names, objects in
// `parameters` to strings.
void ToProtobufJson(const Descriptor& d, google::protobuf::Struct& object);

void ValueToProtobufJson(const FieldDescriptor& f, google::protobuf::Value& v) {
  if (f.cpp_type() == FieldDescriptor::CPPTYPE_ENUM && v.has_string_value()) {
    if (const EnumValueDescriptor* e = ParseCliEnum(*f.enum_type(), v.string_value())) {
      v.set_string_value(e->name());
    }
  } else if (IsJsonObjectString(f) && v.has_struct_value()) {
    // A Struct read from JSON prints back; were it not to, the field stays an object and the
    // parse into the message names it.
    std::string text;
    if (google::protobuf::util::MessageToJsonString(v.struct_value(), &text).ok()) {
      v.set_string_value(text);
    }
  } else if (f.cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE && v.has_struct_value()) {
    ToProtobufJson(*f.message_type(), *v.mutable_struct_value());
  }
}

void ToProtobufJson(const Descriptor& d, google::protobuf::Struct& object) {
  for (auto& [name, value] : *object.mutable_fields()) {
    const FieldDescriptor* f = d.FindFieldByName(name);
    for (int k = 0; f == nullptr && k < d.field_count(); ++k) {
      if (d.field(k)->json_name() == name) f = d.field(k);  // protobuf's camelCase names
    }
    if (f == nullptr) continue;
    if (f->is_map()) {
      if (!value.has_struct_value()) continue;
      for (auto& [k, v] : *value.mutable_struct_value()->mutable_fields()) {
        ValueToProtobufJson(*f->message_type()->map_value(), v);
      }
    } else if (f->is_repeated() && value.has_list_value()) {
      for (google::protobuf::Value& v : *value.mutable_list_value()->mutable_values()) {
        ValueToProtobufJson(*f, v);
      }
    } else {
      ValueToProtobufJson(*f, value);
    }
  }
}

}  // namespace

std::string CliEnumWord(const EnumValueDescriptor& value) {
  std::string name = value.name();
  const std::string prefix = EnumPrefix(*value.type());
  if (name.rfind(prefix, 0) == 0 && name.size() > prefix.size()) name = name.substr(prefix.size());
  return absl::AsciiStrToLower(name);
}

const EnumValueDescriptor* ParseCliEnum(const EnumDescriptor& e, const std::string& text) {
  const std::string lower = absl::AsciiStrToLower(text);
  for (int k = 0; k < e.value_count(); ++k) {
    const EnumValueDescriptor* v = e.value(k);
    if (lower == CliEnumWord(*v) || lower == absl::AsciiStrToLower(v->name())) return v;
  }
  return nullptr;
}

std::string ToCliJson(const Message& message) {
  std::string out;
  AppendMessage(message, out);
  return out;
}

absl::Status FromCliJson(const std::string& text, Message* message) {
  google::protobuf::Struct object;
  if (auto s = google::protobuf::util::JsonStringToMessage(text, &object); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("not a JSON object: ", s.message().ToString()));
  }
  ToProtobufJson(*message->GetDescriptor(), object);
  std::string rewritten;
  if (auto s = google::protobuf::util::MessageToJsonString(object, &rewritten); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("not printable as JSON: ", s.message().ToString()));
  }
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = true;
  if (auto s = google::protobuf::util::JsonStringToMessage(rewritten, message, options); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("not a ", message->GetDescriptor()->name(), ": ", s.message().ToString()));
  }
  return absl::OkStatus();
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

}  // namespace uwb::client
