"""How ASA messages are stored in MCAP: JSON with a JSON Schema per message type (so Foxglove plots every
field), and, for images, an extra `foxglove.CompressedImage` view channel so the video plays.

Lossless path back to the wire: a channel's metadata holds the wire encoding (`application/msgpack;X/vN`);
JSON → the msgspec Struct → MessagePack reproduces the wire payload byte for byte. JSON has no NaN: a
non-finite float (an arm's velocity before its first feedback frame) is written as null, which Foxglove shows
as a missing point, and read back as NaN wherever the Struct has a plain float (±inf also comes back NaN).
"""

from __future__ import annotations

import functools
import json
import math

import msgspec
import msgspec.inspect

from common.codec import encode, parse_encoding
from common.messages import FaceFrame, Message, RgbdFrame, message_type

JSON = "json"
JSONSCHEMA = "jsonschema"
WIRE_ENCODING = "asa_encoding"  # channel metadata: the Zenoh encoding of the wire messages
ROLE = "asa_role"  # channel metadata: "wire" (replayable) or "view" (a Foxglove image view)
VIEW_SUFFIX = "/view"

COMPRESSED_IMAGE = "foxglove.CompressedImage"
COMPRESSED_IMAGE_SCHEMA = {
    "title": COMPRESSED_IMAGE,
    "description": "A compressed image (Foxglove well-known schema)",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"},
        "format": {"type": "string"},
    },
}

_json_encoder = msgspec.json.Encoder()


@functools.cache
def json_schema(cls: type[Message]) -> bytes:
    """The JSON Schema of a message type, self-contained (definitions inlined under $defs)."""
    schema = msgspec.json.schema(cls)
    ref = schema.get("$ref", "")
    if ref.startswith("#/$defs/"):  # Foxglove wants the root to be the object, not a $ref
        root = dict(schema["$defs"][ref.rsplit("/", 1)[-1]])
        root["$defs"] = schema["$defs"]
        schema = root
    return json.dumps(schema).encode()


def to_json(msg: Message) -> bytes:
    return _json_encoder.encode(msg)


@functools.cache
def _json_decoder(cls: type[Message]) -> msgspec.json.Decoder:
    return msgspec.json.Decoder(cls)


def wire_payload(json_data: bytes, wire_encoding: str) -> tuple[Message, bytes]:
    """A recorded JSON message back to its Struct and its MessagePack wire payload."""
    name, _ = parse_encoding(wire_encoding)
    cls = message_type(name)
    try:
        msg = _json_decoder(cls).decode(json_data)
    except msgspec.ValidationError:  # a null where the Struct has a float: a non-finite value, recorded
        msg = msgspec.convert(_null_floats_as_nan(msgspec.json.decode(json_data), msgspec.inspect.type_info(cls)), cls)
    return msg, encode(msg)


def _null_floats_as_nan(value: object, t: msgspec.inspect.Type) -> object:
    """`value` (decoded JSON) with NaN for each null where type `t` has a float that cannot be None."""
    mi = msgspec.inspect
    if value is None:
        return math.nan if isinstance(t, mi.FloatType) else None
    if isinstance(t, mi.StructType) and isinstance(value, dict):
        fields = {f.encode_name: f.type for f in t.fields}
        return {k: _null_floats_as_nan(v, fields[k]) if k in fields else v for k, v in value.items()}
    if isinstance(t, mi.ListType | mi.VarTupleType | mi.SetType | mi.FrozenSetType) and isinstance(value, list):
        return [_null_floats_as_nan(v, t.item_type) for v in value]
    if isinstance(t, mi.TupleType) and isinstance(value, list):
        return [_null_floats_as_nan(v, it) for v, it in zip(value, t.item_types, strict=False)]
    if isinstance(t, mi.DictType) and isinstance(value, dict):
        return {k: _null_floats_as_nan(v, t.value_type) for k, v in value.items()}
    if isinstance(t, mi.UnionType):  # an optional list or struct: the member of the value's JSON kind
        for member in t.types:
            if isinstance(member, mi.StructType) and isinstance(value, dict):
                return _null_floats_as_nan(value, member)
            if isinstance(member, mi.ListType | mi.VarTupleType | mi.TupleType) and isinstance(value, list):
                return _null_floats_as_nan(value, member)
    return value


def image_view(msg: Message) -> bytes | None:
    """A foxglove.CompressedImage for an image message (face JPEG, RGB-D colour), else None."""
    if isinstance(msg, FaceFrame):
        data, fmt, frame_id = msg.jpeg, "jpeg", msg.camera_id
    elif isinstance(msg, RgbdFrame) and msg.color_format in ("jpeg", "png"):
        data, fmt, frame_id = msg.color, msg.color_format, msg.camera_id
    else:
        return None
    sec, nsec = divmod(msg.t_ns, 1_000_000_000)
    view = {"timestamp": {"sec": sec, "nsec": nsec}, "frame_id": frame_id, "data": data, "format": fmt}
    return _json_encoder.encode(view)
