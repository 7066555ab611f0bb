"""The gRPC messages of `trajplan.v1` as the contract's JSON, and back, driven by the message descriptors.

The messages mirror the REST JSON field for field, with one difference: a list of numbers that is one element of
a list (a waypoint, a control point, a sample row) or a per-joint vector is wrapped in a message of one repeated
field (`Waypoint.positions`, `ControlPoint.values`, `JointValues.values`). `to_message` wraps, `to_json` unwraps;
everything else is protobuf's own JSON mapping (`google.protobuf.json_format`), so a field added to the proto
needs no code here.
"""

from __future__ import annotations

from typing import Any

from google.protobuf import json_format
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from google.protobuf.message import Message

_WRAPPED_NAMES = ("positions", "values")


def _wrapped_field(descriptor: Descriptor) -> str | None:
    """The name of a message's only field when it is a repeated number wrapped as a message, else None."""
    fields = descriptor.fields
    if len(fields) == 1 and fields[0].name in _WRAPPED_NAMES and _is_repeated(fields[0]):
        return str(fields[0].name)
    return None


def _is_repeated(field: FieldDescriptor) -> bool:
    return bool(field.is_repeated)


def _is_map(field: FieldDescriptor) -> bool:
    return field.message_type is not None and field.message_type.GetOptions().map_entry


def _convert(data: dict[str, Any], descriptor: Any, wrap: bool) -> dict[str, Any]:
    """Wrap (JSON → proto JSON) or unwrap (proto JSON → JSON) the wrapped lists in `data`, a message of
    `descriptor` (a protobuf Descriptor)."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        field = descriptor.fields_by_name.get(key)
        if field is None or field.message_type is None or _is_map(field):
            out[key] = value  # a scalar, a map, or a name the message lacks (json_format names it)
            continue
        inner = _wrapped_field(field.message_type)
        if inner is not None:
            out[key] = _wrap_rows(value, inner, _is_repeated(field), wrap)
        elif _is_repeated(field):
            out[key] = [_convert(item, field.message_type, wrap) for item in value]
        else:
            out[key] = _convert(value, field.message_type, wrap)
    return out


def _wrap_rows(value: Any, inner: str, repeated: bool, wrap: bool) -> Any:
    if wrap:
        return [{inner: row} for row in value] if repeated else {inner: value}
    return [row[inner] for row in value] if repeated else value[inner]


def to_message(data: dict[str, Any], message_class: type[Message]) -> Message:
    """The contract's JSON object → a message of `message_class`. Raises json_format.ParseError naming a field
    the message does not have (a feature this client's stubs predate)."""
    message = message_class()
    json_format.ParseDict(_convert(data, message_class.DESCRIPTOR, wrap=True), message)
    return message


def to_json(message: Message) -> dict[str, Any]:
    """A message → the contract's JSON object: absent optional fields left out, empty lists kept."""
    data = json_format.MessageToDict(
        message, preserving_proto_field_name=True, always_print_fields_with_no_presence=True
    )
    return _convert(data, message.DESCRIPTOR, wrap=False)
