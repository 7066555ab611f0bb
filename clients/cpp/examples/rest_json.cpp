#include "rest_json.hpp"

#include <stdexcept>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/json_util.h>

namespace trajplan::rest_json {

namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;

// The single repeated double field of a message written as a bare list in REST JSON, or nullptr.
const FieldDescriptor* list_field(const Descriptor* type) {
  if (type->field_count() != 1) return nullptr;
  const FieldDescriptor* only = type->field(0);
  return only->is_repeated() && only->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE ? only : nullptr;
}

// Rewrites every message value in `object` (a JSON object of a message of `type`) between the two shapes:
// wrap = true turns bare lists into {"field": list}, wrap = false the reverse.
void convert(nlohmann::json& object, const Descriptor* type, bool wrap);

void convert_value(nlohmann::json& value, const Descriptor* type, bool wrap) {
  const FieldDescriptor* list = list_field(type);
  if (list == nullptr) {
    if (value.is_object()) convert(value, type, wrap);
  } else if (wrap && value.is_array()) {
    value = nlohmann::json{{list->name(), value}};
  } else if (!wrap && value.is_object() && value.contains(list->name())) {
    value = nlohmann::json(value[list->name()]);
  }
}

void convert(nlohmann::json& object, const Descriptor* type, bool wrap) {
  for (auto& [name, value] : object.items()) {
    const FieldDescriptor* field = type->FindFieldByName(name);
    if (field == nullptr || field->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE || field->is_map()) continue;
    if (field->is_repeated() && value.is_array()) {
      for (auto& element : value) convert_value(element, field->message_type(), wrap);
    } else if (!field->is_repeated()) {
      convert_value(value, field->message_type(), wrap);
    }
  }
}

}  // namespace

void parse(const nlohmann::json& document, google::protobuf::Message& message) {
  if (!document.is_object()) throw std::invalid_argument("the request must be a JSON object");
  nlohmann::json wrapped = document;
  convert(wrapped, message.GetDescriptor(), true);
  const auto status = google::protobuf::util::JsonStringToMessage(wrapped.dump(), &message);
  if (!status.ok()) throw std::invalid_argument(std::string(status.message()));
}

nlohmann::json print(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string text;
  const auto status = google::protobuf::util::MessageToJsonString(message, &text, options);
  if (!status.ok()) throw std::runtime_error(std::string(status.message()));
  nlohmann::json document = nlohmann::json::parse(text);
  convert(document, message.GetDescriptor(), false);
  return document;
}

}  // namespace trajplan::rest_json
