"""Reading recordings back: complete files through the index, files of a killed recorder sequentially."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader

from common.messages import Message
from services.recorder.mcap_format import ROLE, WIRE_ENCODING, wire_payload


@dataclass(frozen=True, slots=True)
class RecordedMessage:
    key: str
    encoding: str  # the wire encoding
    payload: bytes  # the MessagePack wire payload
    message: Message
    log_time_ns: int
    publish_time_ns: int


def _iter_raw(path: Path) -> Iterator[tuple]:
    with open(path, "rb") as f:
        try:
            reader = SeekingReader(f)
            reader.get_summary()
            yield from reader.iter_messages(log_time_order=True)
            return
        except (McapError, ValueError, EOFError):
            pass  # no footer: the recorder was killed; read what was written
    with open(path, "rb") as f:
        try:
            yield from NonSeekingReader(f).iter_messages(log_time_order=False)
        except (McapError, ValueError, EOFError):
            return  # the truncated tail of the last chunk


def read_recording(paths: Path | list[Path]) -> Iterator[RecordedMessage]:
    """The wire messages of one or more recording files (view channels skipped), in log-time order per file."""
    for path in [paths] if isinstance(paths, Path | str) else paths:
        for _schema, channel, message in _iter_raw(Path(path)):
            if channel.metadata.get(ROLE) != "wire":
                continue
            encoding = channel.metadata[WIRE_ENCODING]
            msg, payload = wire_payload(message.data, encoding)
            yield RecordedMessage(channel.topic, encoding, payload, msg, message.log_time, message.publish_time)


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        try:
            return {m.name: dict(m.metadata) for m in SeekingReader(f).iter_metadata()}
        except (McapError, ValueError, EOFError):
            f.seek(0)
            out: dict[str, dict[str, str]] = {}
            try:
                for m in NonSeekingReader(f).iter_metadata():
                    out[m.name] = dict(m.metadata)
            except (McapError, ValueError, EOFError):
                pass
            return out
