"""How ASA messages are stored in MCAP: JSON with a JSON Schema per message type (so Foxglove plots every
field), and, for images, an extra `foxglove.CompressedImage` view channel so the video plays.

Lossless path back to the wire: a channel's metadata holds the wire encoding (`application/msgpack;X/vN`);
JSON → the msgspec Struct → MessagePack reproduces the wire payload byte for byte.
"""

from __future__ import annotations

import functools
import json

import msgspec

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
    msg = _json_decoder(message_type(name)).decode(json_data)
    return msg, encode(msg)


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
