"""What the review reads from a recording: the light messages the flags and signals need, and the face frames
around the flags only.

A complete file is read through its MCAP index: the light channels alone are decoded, and the face video only in
the chunks of each flag's window, so a long session with RGB-D video loads in seconds. A file without an index
(a killed recorder) goes through `read_recording`, which reads it front to back.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import SeekingReader

from common import keys
from common.bus.keyexpr import intersects
from common.codec import parse_encoding
from common.messages import (
    AffectEstimate,
    AssistEvent,
    FaceFrame,
    Message,
    MotionFeatureVector,
    PhysioFeatureVector,
    TaskEvent,
)
from services.recorder.mcap_format import ROLE, WIRE_ENCODING, wire_payload
from services.recorder.reader import UnreadableRecording, check_recording, read_metadata, read_recording

LIGHT_TYPES: tuple[type[Message], ...] = (
    TaskEvent,
    AffectEstimate,
    PhysioFeatureVector,
    MotionFeatureVector,
    AssistEvent,
)
_LIGHT_NAMES = {cls.__name__ for cls in LIGHT_TYPES}
FACE_KEY = keys.face_frame(keys.WILD)  # the sensor hub's face camera (the simulator's own link is not the camera)
NS_MARGIN = 2_000_000_000  # log time (receipt) trails capture time a little: read that much wider


class RecordingError(ValueError):
    """A recording that cannot be reviewed; the message names the file and what is wrong."""


@dataclass(frozen=True)
class Recording:
    paths: tuple[Path, ...]
    messages: list[Message]  # the LIGHT_TYPES messages in event-time order
    metadata: dict[str, str]  # the recorder's session metadata (participant, group, site, …)


def open_recording(paths: Iterable[Path]) -> Recording:
    paths = tuple(Path(p) for p in paths)
    for path in paths:
        if not path.is_file():
            raise RecordingError(f"{path}: no such recording")
    messages: list[Message] = []
    metadata: dict[str, str] = {}
    for path in paths:
        try:
            check_recording(path)
            messages += _read(path, _LIGHT_NAMES, None)
            metadata = read_metadata(path).get("asa.session", {}) or metadata
        except UnreadableRecording as exc:
            raise RecordingError(str(exc)) from None
        except (McapError, ValueError, EOFError, OSError) as exc:
            raise RecordingError(f"{path}: not a readable MCAP recording ({exc})") from None
    messages.sort(key=lambda m: m.t_ns)
    return Recording(paths, messages, metadata)


def face_frames(paths: Iterable[Path], windows_ns: list[tuple[int, int]]) -> Iterator[FaceFrame]:
    """The face-camera frames whose capture time lies in one of the windows, each frame once."""
    merged = _merged(windows_ns)
    for path in paths:
        yield from _read(Path(path), {FaceFrame.__name__}, merged)  # type: ignore[misc]


def _merged(windows_ns: list[tuple[int, int]]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for lo, hi in sorted(windows_ns):
        if out and lo <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


def _read(path: Path, types: set[str], windows_ns: list[tuple[int, int]] | None) -> Iterator[Message]:
    with open(path, "rb") as f:
        reader = SeekingReader(f)
        try:
            summary = reader.get_summary()
        except (McapError, ValueError, EOFError):
            summary = None
        if summary is None or not summary.chunk_indexes:
            yield from _read_sequentially(path, types, windows_ns)
            return
        encodings = {
            c.topic: c.metadata[WIRE_ENCODING]
            for c in summary.channels.values()
            if c.metadata.get(ROLE) == "wire" and parse_encoding(c.metadata[WIRE_ENCODING])[0] in types
        }
        topics = [t for t in encodings if FaceFrame.__name__ not in types or intersects(FACE_KEY, t)]
        if not topics:
            return
        for lo, hi in windows_ns if windows_ns is not None else [(None, None)]:
            start = None if lo is None else max(0, lo - NS_MARGIN)
            end = None if hi is None else hi + NS_MARGIN
            for _, channel, record in reader.iter_messages(topics=topics, starting_at=start, ending_at=end):
                msg, _ = wire_payload(record.data, encodings[channel.topic])
                if lo is None or lo <= msg.t_ns <= hi:
                    yield msg


def _read_sequentially(path: Path, types: set[str], windows_ns: list[tuple[int, int]] | None) -> Iterator[Message]:
    for r in read_recording(path):
        if type(r.message).__name__ not in types:
            continue
        if isinstance(r.message, FaceFrame) and not intersects(FACE_KEY, r.key):
            continue
        if windows_ns is None or any(lo <= r.message.t_ns <= hi for lo, hi in windows_ns):
            yield r.message
