#include "proto/json.h"

#include <cmath>
#include <memory>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "google/protobuf/descriptor.h"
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

absl::StatusOr<std::string> Print(const google::protobuf::Message& message) {
  std::unique_ptr<google::protobuf::Message> rounded(message.New());
  rounded->CopyFrom(message);
  RoundForDisplay(*rounded);
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  const auto status = google::protobuf::util::MessageToJsonString(*rounded, &out, options);
  if (!status.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot print ", message.GetTypeName(), " as JSON: ", status.ToString()));
  }
  return out;
}

}  // namespace uwb::proto_json
