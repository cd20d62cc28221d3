"""Foxglove's official message definitions, for checking what the recorder writes.

The definitions come from the ``foxglove-schemas-protobuf`` package (Foxglove's own compiled
``foxglove/*.proto`` files, MIT licence; a ``[dev]`` dependency): ``message_class(name)`` is
the protobuf class of ``foxglove.<Name>``. A document of a ``json``-encoded Foxglove channel is
decoded with ``decode(name, doc)``: protobuf's own JSON parser (``json_format.ParseDict`` with
``ignore_unknown_fields=False``), so a field name Foxglove does not define, a value of the wrong
type, a string for a number or a number for a string is an error. The one difference between
Foxglove's JSON encoding and protobuf's canonical JSON mapping is time: Foxglove writes
``time``/``duration`` fields as ``{"sec": int, "nsec": int}`` objects (its JSON Schemas say so),
protobuf's mapping of ``google.protobuf.Timestamp``/``Duration`` is an RFC 3339 / ``"1.5s"``
string; ``decode`` converts exactly those fields, guided by the descriptor, and rejects a time
object with other keys or an ``nsec`` outside [0, 1e9). Two more things protobuf's mapping
lets through and Foxglove's JSON does not have are errors too: a number written as a string
(``"1.5"`` for a double), and an enum value the enum does not define (open proto3 enums take
any integer).

``shape(name)`` is the definition as a tree of JSON types, comparable with a JSON Schema's
(``schema_shape``), so the schemas embedded in a recording can be checked field for field.
"""

from __future__ import annotations

import importlib
from typing import Any

from google.protobuf import json_format
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from google.protobuf.duration_pb2 import Duration
from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp

_TIME_TYPES = {"google.protobuf.Timestamp": Timestamp, "google.protobuf.Duration": Duration}
_T = FieldDescriptor
_JSON_TYPE = {
    _T.TYPE_DOUBLE: "number", _T.TYPE_FLOAT: "number",
    **dict.fromkeys((_T.TYPE_INT32, _T.TYPE_INT64, _T.TYPE_UINT32, _T.TYPE_UINT64,
                     _T.TYPE_SINT32, _T.TYPE_SINT64, _T.TYPE_FIXED32, _T.TYPE_FIXED64,
                     _T.TYPE_SFIXED32, _T.TYPE_SFIXED64), "integer"),
    _T.TYPE_BOOL: "boolean", _T.TYPE_STRING: "string", _T.TYPE_BYTES: "string",
}


def message_class(name: str) -> type[Message]:
    """The protobuf class of Foxglove message ``foxglove.<Name>``."""
    short = name.removeprefix("foxglove.")
    if short == name:
        raise KeyError(f"{name} is not a Foxglove message")
    module = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
    return getattr(module, short)


def _repeated(field: FieldDescriptor) -> bool:
    if hasattr(field, "is_repeated"):  # protobuf >= 6 (``label`` is deprecated there)
        return field.is_repeated
    return field.label == FieldDescriptor.LABEL_REPEATED


def _time(value: Any, cls: type, where: str) -> str:
    if not (isinstance(value, dict) and set(value) == {"sec", "nsec"}
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value.values())
            and 0 <= value["nsec"] < 10**9):
        raise ValueError(f"{where}: a Foxglove time is {{'sec': int, 'nsec': 0..999999999}}, "
                         f"got {value!r}")
    msg = cls()
    msg.FromNanoseconds(value["sec"] * 10**9 + value["nsec"])
    return msg.ToJsonString()


def _to_proto_json(doc: Any, desc: Descriptor, where: str) -> Any:
    """``doc`` with its time fields in protobuf's JSON form; everything else untouched, so
    ParseDict judges it."""
    if not isinstance(doc, dict):
        return doc  # ParseDict reports the wrong type
    out = dict(doc)
    for key, value in doc.items():
        field = desc.fields_by_name.get(key)
        if field is None:
            continue  # ParseDict reports the unknown field
        at = f"{where}.{key}"
        items = value if _repeated(field) and isinstance(value, list) else [value]
        conv = []
        for k, v in enumerate(items):
            here = f"{at}[{k}]" if _repeated(field) else at
            if field.message_type is not None and field.message_type.full_name in _TIME_TYPES:
                v = _time(v, _TIME_TYPES[field.message_type.full_name], here)
            elif field.message_type is not None:
                v = _to_proto_json(v, field.message_type, here)
            elif _JSON_TYPE.get(field.type) in ("number", "integer"):
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise ValueError(f"{here}: Foxglove's JSON has numbers here, got {v!r}")
            elif field.enum_type is not None and isinstance(v, int):
                if v not in field.enum_type.values_by_number:
                    raise ValueError(f"{here}: {v} is not a {field.enum_type.full_name} "
                                     f"({sorted(field.enum_type.values_by_number)})")
            conv.append(v)
        out[key] = conv if _repeated(field) and isinstance(value, list) else conv[0]
    return out


def decode(name: str, doc: dict[str, Any]) -> Message:
    """Document ``doc`` of a JSON-encoded ``foxglove.<Name>`` channel as that protobuf message;
    raises (json_format.ParseError or ValueError) on anything Foxglove's definition lacks."""
    cls = message_class(name)
    return json_format.ParseDict(_to_proto_json(doc, cls.DESCRIPTOR, name), cls(),
                                 ignore_unknown_fields=False)


def shape(name: str) -> dict[str, Any]:
    """Foxglove's definition of ``foxglove.<Name>`` as {field: its shape} (see ``_shape``)."""
    return _shape(message_class(name).DESCRIPTOR)


def _shape(desc: Descriptor) -> dict[str, Any]:
    """{field: JSON type, ``[shape]`` for a repeated field, a nested dict for a message,
    ``("enum", values)`` for an enum}; times are ``{sec, nsec}`` integers as Foxglove writes
    them."""
    out: dict[str, Any] = {}
    for f in desc.fields:
        if f.message_type is not None and f.message_type.full_name in _TIME_TYPES:
            s: Any = {"sec": "integer", "nsec": "integer"}
        elif f.message_type is not None:
            s = _shape(f.message_type)
        elif f.enum_type is not None:
            s = ("enum", tuple(sorted(f.enum_type.values_by_number)))
        else:
            s = _JSON_TYPE[f.type]
        out[f.name] = [s] if _repeated(f) else s
    return out


def schema_shape(schema: dict[str, Any]) -> Any:
    """The same tree for a JSON Schema (an object's properties, array items, integer consts of
    a ``oneOf`` as an enum)."""
    if "oneOf" in schema and all("const" in s for s in schema["oneOf"]):
        return ("enum", tuple(sorted(s["const"] for s in schema["oneOf"])))
    typ = schema.get("type")
    if typ == "array":
        return [schema_shape(schema.get("items", {}))]
    if typ == "object":
        return {k: schema_shape(v) for k, v in schema.get("properties", {}).items()}
    return typ
