"""The gRPC messages of `trajplan.v1` as the contract's JSON, and back, driven by the message descriptors.

The messages mirror the REST JSON field for field, with three differences:
- a list of numbers that is one element of a list (a waypoint, a control point, a sample row) or a per-joint
  vector is wrapped in a message of one repeated field (`Waypoint.positions`, `ControlPoint.values`,
  `JointValues.values`);
- proto3 cannot tell an empty repeated field from an absent one: `to_json` leaves an empty list out, as the
  server's own translation does (`trajplan.api.grpc.request_to_dict`: a request of `poses` has no `waypoints`,
  a response without poses no `waypoints`); maps stay present;
- samples of sample_format "joint_trajectory" are REST's `samples` object itself but `Samples.joint_trajectory`
  (field 6) in gRPC: `to_json` writes such a Samples as its joint trajectory (`_INLINED`).
`to_message` wraps the lists and leaves the rest to protobuf's JSON mapping (`json_format.ParseDict`); `to_json`
walks the message itself, because `json_format.MessageToDict` visits every number in Python (a reply of 250,000
sample values: 0.34 s against this walk's 0.055 s). A field added to the proto needs no code here.
"""

from __future__ import annotations

from typing import Any

from google.protobuf import json_format
from google.protobuf.message import Message

_WRAPPED_NAMES = ("positions", "values")
# Message (full name) → the field that, when set, is the whole message in REST's JSON.
_INLINED = {"trajplan.v1.Samples": "joint_trajectory"}


def _wrapped_field(descriptor: Any) -> str | None:
    """The name of a message's only field when it is a repeated number wrapped as a message, else None."""
    fields = descriptor.fields
    if len(fields) == 1 and fields[0].name in _WRAPPED_NAMES and fields[0].is_repeated:
        return str(fields[0].name)
    return None


def _is_map(field: Any) -> bool:
    return field.message_type is not None and bool(field.message_type.GetOptions().map_entry)


def _wrapped(data: dict[str, Any], descriptor: Any) -> dict[str, Any]:
    """`data`, a JSON object for a message of `descriptor`, with its wrapped lists as the proto's JSON has them."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        field = descriptor.fields_by_name.get(key)
        if field is None or field.message_type is None or _is_map(field):
            out[key] = value  # a scalar, a map, or a name the message lacks (ParseDict names it)
            continue
        inner = _wrapped_field(field.message_type)
        if inner is not None:
            out[key] = [{inner: row} for row in value] if field.is_repeated else {inner: value}
        elif field.is_repeated:
            out[key] = [_wrapped(item, field.message_type) for item in value]
        else:
            out[key] = _wrapped(value, field.message_type)
    return out


def to_message(data: dict[str, Any], message_class: type[Message]) -> Message:
    """The contract's JSON object → a message of `message_class`. Raises json_format.ParseError naming a field
    the message does not have (a feature this client's stubs predate)."""
    message = message_class()
    json_format.ParseDict(_wrapped(data, message_class.DESCRIPTOR), message)
    return message


def to_json(message: Message) -> dict[str, Any]:
    """A message → the contract's JSON object: unset optional fields and sub-messages and empty lists left out,
    every other field (maps included, even empty) present; numbers stay Python numbers (inf and nan included)."""
    inlined = _INLINED.get(message.DESCRIPTOR.full_name)
    if inlined is not None and message.HasField(inlined):
        return to_json(getattr(message, inlined))
    out: dict[str, Any] = {}
    for field in message.DESCRIPTOR.fields:
        if field.has_presence and not message.HasField(field.name):
            continue
        value = getattr(message, field.name)
        if field.is_repeated and not _is_map(field) and not value:
            continue  # proto3: an empty list is an absent one
        out[field.name] = _field_json(field, value)
    return out


def _field_json(field: Any, value: Any) -> Any:
    if _is_map(field):
        valued_by_message = field.message_type.fields_by_name["value"].message_type is not None
        return {key: to_json(item) if valued_by_message else item for key, item in value.items()}
    if field.message_type is None:
        return list(value) if field.is_repeated else value
    inner = _wrapped_field(field.message_type)
    if inner is not None:
        return [list(getattr(row, inner)) for row in value] if field.is_repeated else list(getattr(value, inner))
    return [to_json(item) for item in value] if field.is_repeated else to_json(value)
