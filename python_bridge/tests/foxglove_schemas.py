"""Foxglove's JSON schemas, from Foxglove's own schema package, and a check of episode MCAPs against them.

No package on PyPI, crates.io or Debian ships Foxglove's JSON schema files: the Python SDK (``foxglove-sdk``)
and the Rust crate (``foxglove``) carry the message types as protobuf descriptors, as does
``foxglove-schemas-protobuf``, Foxglove's published schema package for Python. ``official_schema`` builds
the JSON schema of a ``foxglove.*`` message from that package's descriptors with the mapping Foxglove's
JSON schemas use: ``google.protobuf.Timestamp`` as ``time {sec, nsec}``, ``bytes`` as a base64 string,
doubles as numbers, unsigned integers as integers >= 0, repeated fields as arrays, nested messages inline.
Unlike the published files it also sets ``additionalProperties: false``, so a message may use only
Foxglove's fields.

``python foxglove_schemas.py FILE [FILE...]`` checks every message of each episode file (and the schemas
embedded in it) and prints one JSON summary line per file; the Rust test ``tests/export_cli.rs`` runs it
on a generated dataset.
"""

import importlib
import json
import sys

import jsonschema
from google.protobuf.descriptor import FieldDescriptor as FD
from mcap.reader import make_reader

UNSIGNED = {FD.TYPE_UINT32, FD.TYPE_UINT64, FD.TYPE_FIXED32, FD.TYPE_FIXED64}
SIGNED = {FD.TYPE_INT32, FD.TYPE_INT64, FD.TYPE_SINT32, FD.TYPE_SINT64, FD.TYPE_SFIXED32, FD.TYPE_SFIXED64}


def _time() -> dict:
    return {"type": "object", "title": "time", "additionalProperties": False,
            "properties": {"sec": {"type": "integer", "minimum": 0},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}


def _field(field) -> dict:
    if field.type == FD.TYPE_MESSAGE:
        if field.message_type.full_name == "google.protobuf.Timestamp":
            schema = _time()
        else:
            schema = _message(field.message_type)
    elif field.type == FD.TYPE_ENUM:
        schema = {"oneOf": [{"title": v.name, "const": v.number} for v in field.enum_type.values]}
    elif field.type == FD.TYPE_BYTES:
        schema = {"type": "string", "contentEncoding": "base64"}
    elif field.type == FD.TYPE_STRING:
        schema = {"type": "string"}
    elif field.type == FD.TYPE_BOOL:
        schema = {"type": "boolean"}
    elif field.type in (FD.TYPE_DOUBLE, FD.TYPE_FLOAT):
        schema = {"type": "number"}
    elif field.type in UNSIGNED:
        schema = {"type": "integer", "minimum": 0}
    elif field.type in SIGNED:
        schema = {"type": "integer"}
    else:
        raise ValueError(f"unmapped protobuf type {field.type} of {field.full_name}")
    return {"type": "array", "items": schema} if field.is_repeated else schema


def _message(descriptor) -> dict:
    return {"title": descriptor.full_name, "type": "object", "additionalProperties": False,
            "properties": {f.name: _field(f) for f in descriptor.fields}}


def official_schema(name: str) -> dict:
    """The JSON schema of Foxglove message ``name`` (``foxglove.CompressedImage``)."""
    short = name.removeprefix("foxglove.")
    module = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
    return _message(module.DESCRIPTOR.message_types_by_name[short])


def shape(schema: dict):
    """A schema's structure without its prose: property names and JSON types, nested."""
    kind = schema.get("type")
    if kind == "object" or "properties" in schema:
        return {key: shape(value) for key, value in schema.get("properties", {}).items()}
    if kind == "array":
        return [shape(schema.get("items", {}))]
    return kind


def check_file(path) -> dict:
    """Validates every ``foxglove.*`` message of an episode against Foxglove's schema, every message
    against its embedded schema, and each embedded ``foxglove.*`` schema's structure against Foxglove's."""
    counts: dict[str, int] = {}
    validators: dict[int, tuple] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.id not in validators:
                embedded = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(embedded)
                official = None
                if schema.name.startswith("foxglove."):
                    official = official_schema(schema.name)
                    assert shape(embedded) == shape(official), (schema.name, shape(embedded), shape(official))
                    official = jsonschema.Draft202012Validator(official)
                validators[channel.id] = (jsonschema.Draft202012Validator(embedded), official)
            body = json.loads(message.data)
            for validator in validators[channel.id]:
                if validator is not None:
                    errors = sorted(validator.iter_errors(body), key=str)
                    assert not errors, f"{path}: {channel.topic} message {message.sequence}: {errors[0].message}"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return {"file": str(path), "messages": counts}


if __name__ == "__main__":
    for name in sys.argv[1:]:
        print(json.dumps(check_file(name)))
