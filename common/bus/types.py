"""Small types shared by the bus implementations and their channels."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Mode(enum.Enum):
    """Subscriber delivery: LATEST keeps the newest `capacity` samples (drop oldest, for streams);
    FIFO keeps every sample in order and applies back-pressure when full (commands and events)."""

    LATEST = "latest"
    FIFO = "fifo"


@dataclass(frozen=True, slots=True)
class RawMessage:
    """A sample delivered without decoding (recorder, replay): key, encoding string and payload bytes."""

    key: str
    encoding: str
    payload: bytes
    t_recv_ns: int
