"""MessagePack encoding of wire messages, with the schema name and version in the encoding string."""

from __future__ import annotations

import functools

import msgspec

from common.messages import Message, message_type

ENCODING_PREFIX = "application/msgpack;"

_encoder = msgspec.msgpack.Encoder()


class DecodeError(ValueError):
    """A payload that cannot become the expected message; the message names the key, schema and reason."""


def encoding_of(cls: type[Message]) -> str:
    """`application/msgpack;PpgBatch/v1`."""
    return ENCODING_PREFIX + cls.schema_id()


def encode(msg: Message) -> bytes:
    return _encoder.encode(msg)


def parse_encoding(encoding: str) -> tuple[str, int]:
    """Splits `application/msgpack;Name/vN` into (Name, N); raises DecodeError for anything else."""
    if not encoding.startswith(ENCODING_PREFIX):
        raise DecodeError(f"encoding {encoding!r} is not {ENCODING_PREFIX}<Schema>/v<N>")
    schema = encoding[len(ENCODING_PREFIX) :]
    name, sep, version = schema.rpartition("/v")
    if not sep or not name or not version.isdigit():
        raise DecodeError(f"encoding {encoding!r} has no <Schema>/v<N> suffix")
    return name, int(version)


@functools.cache
def _decoder(cls: type[Message]) -> msgspec.msgpack.Decoder:
    return msgspec.msgpack.Decoder(cls)


def decode(payload: bytes, cls: type[Message], key: str = "", encoding: str | None = None) -> Message:
    """Decodes `payload` as `cls`, checking the schema in `encoding` when given."""
    if encoding is not None:
        name, version = parse_encoding(encoding)
        if name != cls.__name__ or version != cls.SCHEMA_VERSION:
            raise DecodeError(f"{key}: got schema {name}/v{version}, expected {cls.schema_id()}")
    try:
        return _decoder(cls).decode(payload)
    except msgspec.ValidationError as exc:
        raise DecodeError(f"{key}: invalid {cls.schema_id()}: {exc}") from None
    except msgspec.DecodeError as exc:
        raise DecodeError(f"{key}: undecodable {cls.schema_id()} payload ({len(payload)} bytes): {exc}") from None


def decode_any(payload: bytes, encoding: str, key: str = "") -> Message:
    """Decodes a payload of whatever registered schema its encoding names."""
    name, _ = parse_encoding(encoding)
    try:
        cls = message_type(name)
    except KeyError as exc:
        raise DecodeError(f"{key}: {exc.args[0]}") from None
    return decode(payload, cls, key, encoding)
