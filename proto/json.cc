#include "proto/json.h"

#include <cmath>
#include <memory>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/field_mask.pb.h"
#include "google/protobuf/util/field_mask_util.h"
#include "google/protobuf/util/json_util.h"

namespace uwb::proto_json {
namespace {

using google::protobuf::FieldDescriptor;

// How many units a double field is rounded to a fraction of (10'000: 0.1 mm); 0 keeps it whole.
double ScaleOf(const FieldDescriptor& field) {
  const std::string_view name = field.name();
  if (name.ends_with("_m") || name.ends_with("_mps")) return 1e4;
  if (name == "dop") return 1e3;
  return 0;
}

// n / 10'000 is the double nearest the decimal, which prints in its few digits; n * 1e-4 may be
// one ulp off it and print as 1.2345000000000002.
double Rounded(double value, double scale) {
  if (!std::isfinite(value)) return value;
  return std::round(value * scale) / scale;
}

}  // namespace

void RoundForDisplay(google::protobuf::Message& message) {
  const google::protobuf::Reflection& reflection = *message.GetReflection();
  std::vector<const FieldDescriptor*> fields;
  reflection.ListFields(message, &fields);  // only the fields that are set
  for (const FieldDescriptor* field : fields) {
    if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      if (field->is_map()) continue;  // ours map to scalars
      if (field->is_repeated()) {
        for (int k = 0; k < reflection.FieldSize(message, field); ++k) {
          RoundForDisplay(*reflection.MutableRepeatedMessage(&message, field, k));
        }
      } else {
        RoundForDisplay(*reflection.MutableMessage(&message, field));
      }
      continue;
    }
    if (field->cpp_type() != FieldDescriptor::CPPTYPE_DOUBLE) continue;
    const double scale = ScaleOf(*field);
    if (scale == 0) continue;
    if (field->is_repeated()) {
      for (int k = 0; k < reflection.FieldSize(message, field); ++k) {
        reflection.SetRepeatedDouble(
            &message, field, k, Rounded(reflection.GetRepeatedDouble(message, field, k), scale));
      }
    } else {
      reflection.SetDouble(&message, field, Rounded(reflection.GetDouble(message, field), scale));
    }
  }
}

namespace {

absl::StatusOr<std::string> PrintWhole(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  const auto status = google::protobuf::util::MessageToJsonString(message, &out, options);
  if (!status.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot print ", message.GetTypeName(), " as JSON: ", status.ToString()));
  }
  return out;
}

// `message` rounded for display and printed.
absl::StatusOr<std::string> PrintRounded(const google::protobuf::Message& message) {
  std::unique_ptr<google::protobuf::Message> rounded(message.New());
  rounded->CopyFrom(message);
  RoundForDisplay(*rounded);
  return PrintWhole(*rounded);
}

}  // namespace

absl::StatusOr<std::string> Print(const google::protobuf::Message& message) {
  // With zero values printed, protobuf's printer holds the whole message as a tree of nodes
  // while it prints: a page of 100 zones of 1000 vertices took 115 MB, and each worker thread's
  // heap kept it. A long list at the top (a page of zones, a track) is therefore copied, rounded
  // and printed one element at a time and spliced into the JSON of the rest, which is the very
  // same text.
  const google::protobuf::Descriptor& type = *message.GetDescriptor();
  const google::protobuf::Reflection& reflection = *message.GetReflection();
  std::vector<const FieldDescriptor*> lists;
  google::protobuf::FieldMask others;
  for (int k = 0; k < type.field_count(); ++k) {
    const FieldDescriptor* field = type.field(k);
    if (field->is_repeated() && !field->is_map() &&
        field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE &&
        reflection.FieldSize(message, field) > 1) {
      lists.push_back(field);
    } else {
      others.add_paths(field->name());
    }
  }
  if (lists.empty()) return PrintRounded(message);
  std::unique_ptr<google::protobuf::Message> rest(message.New());
  google::protobuf::util::FieldMaskUtil::MergeMessageTo(message, others, {}, rest.get());
  absl::StatusOr<std::string> out = PrintRounded(*rest);
  if (!out.ok()) return out;
  for (const FieldDescriptor* field : lists) {
    const std::string empty = absl::StrCat("\"", field->name(), "\":[]");
    const size_t at = out->find(empty);
    // Only where the empty list is found once (no nested field of the same name).
    if (at == std::string::npos || out->find(empty, at + 1) != std::string::npos) {
      return PrintRounded(message);
    }
    std::vector<std::string> elements;
    size_t bytes = out->size();
    for (int k = 0; k < reflection.FieldSize(message, field); ++k) {
      absl::StatusOr<std::string> element =
          PrintRounded(reflection.GetRepeatedMessage(message, field, k));
      if (!element.ok()) return element;
      bytes += element->size() + 1;
      elements.push_back(*std::move(element));
    }
    std::string spliced;
    spliced.reserve(bytes);
    spliced.append(*out, 0, at + empty.size() - 1);  // through '['
    for (size_t k = 0; k < elements.size(); ++k) {
      if (k > 0) spliced += ',';
      spliced += elements[k];
      std::string().swap(elements[k]);
    }
    spliced.append(*out, at + empty.size() - 1);  // from ']'
    *out = std::move(spliced);
  }
  return out;
}

}  // namespace uwb::proto_json
