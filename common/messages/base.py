"""The wire-message base: every message is a frozen msgspec Struct with a schema name, version and delivery class.

The schema name and version travel in the Zenoh encoding (`application/msgpack;PpgBatch/v1`), so a receiver
knows what it got before decoding and a recording stays self-describing.
"""

from __future__ import annotations

import enum
from typing import ClassVar

import msgspec


class Delivery(enum.Enum):
    """How a message type travels: streams may drop under congestion, commands and events must not."""

    STREAM = "stream"
    EVENT = "event"
    COMMAND = "command"

    @property
    def reliable(self) -> bool:
        return self is not Delivery.STREAM


class Message(msgspec.Struct, frozen=True, kw_only=True):
    """Base of every wire message. `t_ns` is the source timestamp: integer ns since the UTC epoch."""

    SCHEMA_VERSION: ClassVar[int] = 1
    DELIVERY: ClassVar[Delivery] = Delivery.STREAM

    t_ns: int

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        register(cls)

    @classmethod
    def schema_id(cls) -> str:
        return f"{cls.__name__}/v{cls.SCHEMA_VERSION}"


_REGISTRY: dict[str, type[Message]] = {}


def register(cls: type[Message]) -> None:
    name = cls.__name__
    if name.startswith("_"):  # a shared base of several messages, never sent itself
        return
    if name in _REGISTRY and _REGISTRY[name] is not cls:
        raise TypeError(f"two wire messages are named {name!r}: {_REGISTRY[name].__module__} and {cls.__module__}")
    _REGISTRY[name] = cls


def message_type(name: str) -> type[Message]:
    """The message class registered under `name` (the schema name in the encoding)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown message schema {name!r}; known: {', '.join(sorted(_REGISTRY))}") from None


def message_types() -> dict[str, type[Message]]:
    return dict(_REGISTRY)
