"""Reading recordings back: complete files through the index, files of a killed recorder sequentially."""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import msgspec
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader

from common.bus.channel import RateLimitedLog
from common.messages import Message
from services.recorder.mcap_format import ROLE, WIRE_ENCODING, wire_payload

skipped_log = RateLimitedLog(logging.getLogger("asa.recorder"))
# what the mcap readers raise on a file cut short: no footer, or a tail cut inside a record (a short read
# unpacks too few bytes, a seek before the start is EINVAL)
_TRUNCATED = (McapError, ValueError, EOFError, struct.error, OSError)

MCAP_MAGIC = b"\x89MCAP0\r\n"  # the first 8 bytes of every MCAP file


class UnreadableRecording(ValueError):
    """A file that is not an MCAP recording (or cannot be opened); the message names it."""


def check_recording(path: Path | str) -> None:
    """Raises UnreadableRecording unless `path` opens and starts as an MCAP file does."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise UnreadableRecording(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not head:
        raise UnreadableRecording(f"{path}: empty (a recorder stopped before it wrote anything)")
    if head != MCAP_MAGIC:
        raise UnreadableRecording(f"{path}: not an MCAP recording (it does not begin with the MCAP magic bytes)")


def recordings_problem(paths: list[Path]) -> str | None:
    """What keeps `paths` from being read as recordings (the missing ones, else the first unreadable), or None."""
    missing = [str(p) for p in paths if not Path(p).exists()]
    if missing:
        return f"no such recording: {', '.join(missing)}"
    try:
        for path in paths:
            check_recording(path)
    except UnreadableRecording as exc:
        return str(exc)
    return None


@dataclass(frozen=True, slots=True)
class RecordedMessage:
    key: str
    encoding: str  # the wire encoding
    payload: bytes  # the MessagePack wire payload
    message: Message
    log_time_ns: int
    publish_time_ns: int


def _iter_raw(path: Path) -> Iterator[tuple]:
    check_recording(path)
    with open(path, "rb") as f:
        try:
            reader = SeekingReader(f)
            reader.get_summary()
            yield from reader.iter_messages(log_time_order=True)
            return
        except _TRUNCATED:
            pass  # no footer: the recorder was killed; read what was written
    with open(path, "rb") as f:
        try:
            yield from NonSeekingReader(f).iter_messages(log_time_order=False)
        except _TRUNCATED:
            return  # the truncated tail of the last chunk


def read_recording(paths: Path | list[Path]) -> Iterator[RecordedMessage]:
    """The wire messages of one or more recording files (view channels skipped), in log-time order per file."""
    for path in [paths] if isinstance(paths, Path | str) else paths:
        for _schema, channel, message in _iter_raw(Path(path)):
            if channel.metadata.get(ROLE) != "wire":
                continue
            encoding = channel.metadata[WIRE_ENCODING]
            try:
                msg, payload = wire_payload(message.data, encoding)
            except (msgspec.ValidationError, msgspec.DecodeError, KeyError, ValueError) as exc:
                # one message the reader cannot map back (a schema since changed): skipped, said, the rest read
                skipped_log.warning(channel.topic, f"{path}: skipped a message on {channel.topic}: {exc}")
                continue
            yield RecordedMessage(channel.topic, encoding, payload, msg, message.log_time, message.publish_time)


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    check_recording(path)
    with open(path, "rb") as f:
        try:
            return {m.name: dict(m.metadata) for m in SeekingReader(f).iter_metadata()}
        except _TRUNCATED:
            f.seek(0)
            out: dict[str, dict[str, str]] = {}
            try:
                for m in NonSeekingReader(f).iter_metadata():
                    out[m.name] = dict(m.metadata)
            except _TRUNCATED:
                pass
            return out
