// The REST / CLI JSON shape of trajplan's messages, converted to and from the gRPC messages.
//
// The two differ in one way only: where the proto has a message whose one field is a repeated double (a
// Waypoint's `positions`, a ControlPoint's or JointValues' `values`), the REST JSON has the bare list, e.g.
// "waypoints": [[0, 0.1, …], …] for [{"positions": [0, 0.1, …]}, …]. Everything else is protobuf's JSON
// mapping with the proto's own field names, so fields added to the proto need no change here.
#pragma once

#include <string>

#include <google/protobuf/message.h>
#include <nlohmann/json.hpp>

namespace trajplan::rest_json {

// Fills `message` from a REST-shaped JSON object. Throws std::invalid_argument with protobuf's message naming
// the field (an unknown field, a value of the wrong type).
void parse(const nlohmann::json& document, google::protobuf::Message& message);

// The REST-shaped JSON of `message`; fields at their default value are written too, absent optional ones not.
nlohmann::json print(const google::protobuf::Message& message);

}  // namespace trajplan::rest_json
