"""The MCAP writer of the recorder: one channel per key, chunked, flushed every `flush_s` so that a killed
recorder loses at most that much and leaves a readable file; rotation by size and duration."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from mcap.writer import CompressionType, Writer

from common.codec import encoding_of
from common.messages import Message
from services.recorder.mcap_format import (
    COMPRESSED_IMAGE,
    COMPRESSED_IMAGE_SCHEMA,
    JSON,
    JSONSCHEMA,
    ROLE,
    VIEW_SUFFIX,
    WIRE_ENCODING,
    image_view,
    json_schema,
    to_json,
)

log = logging.getLogger("asa.recorder")


@dataclass
class _File:
    path: Path
    stream: IO[bytes]
    writer: Writer
    opened_ns: int
    schemas: dict[str, int] = field(default_factory=dict)
    channels: dict[tuple[str, int], int] = field(default_factory=dict)
    messages: int = 0


class RecordingWriter:
    """Writes messages to `<directory>/<name>-<n>.mcap`, rotating at `max_bytes` or `max_duration_s`."""

    def __init__(
        self,
        directory: Path,
        name: str,
        metadata: dict[str, str],
        max_bytes: int = 1 << 30,
        max_duration_s: float = 3600.0,
        chunk_size: int = 1 << 20,
    ):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.metadata = dict(metadata)
        self.max_bytes = max_bytes
        self.max_duration_ns = int(max_duration_s * 1e9)
        self.chunk_size = chunk_size
        self.paths: list[Path] = []
        self._file: _File | None = None
        self.total_messages = 0
        self._sticky: dict[str, dict[str, str]] = {}  # records every file of the session carries (see `keep`)

    @property
    def current_path(self) -> Path | None:
        return self._file.path if self._file else None

    def _open(self, t_ns: int) -> _File:
        # the next free index: a recorder restarted after a crash (same name) goes on after the files the
        # crash left, never over them
        index = len(self.paths)
        while True:
            path = self.directory / f"{self.name}-{index:03d}.mcap"
            try:
                stream = open(path, "xb")  # noqa: SIM115 - owned by the _File until rotation or close
                break
            except FileExistsError:
                index += 1
        writer = Writer(stream, chunk_size=self.chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile="", library="asa-recorder")
        writer.add_metadata("asa.session", self.metadata)
        for name, data in self._sticky.items():  # a rotated file still says what runs and which trial is on
            writer.add_metadata(name, data)
        self.paths.append(path)
        log.info("recording to %s", path)
        return _File(path, stream, writer, t_ns)

    def _schema(self, f: _File, name: str, data: bytes) -> int:
        sid = f.schemas.get(name)
        if sid is None:
            sid = f.schemas[name] = f.writer.register_schema(name=name, encoding=JSONSCHEMA, data=data)
        return sid

    def _channel(self, f: _File, topic: str, schema_id: int, metadata: dict[str, str]) -> int:
        # one channel per key and message type: a key that (wrongly) carries two types still reads back right
        cid = f.channels.get((topic, schema_id))
        if cid is None:
            cid = f.channels[(topic, schema_id)] = f.writer.register_channel(topic, JSON, schema_id, metadata)
        return cid

    def write(self, key: str, msg: Message, log_time_ns: int, sequence: int = 0) -> None:
        f = self._rotate_if_needed(log_time_ns)
        cls = type(msg)
        sid = self._schema(f, cls.__name__, json_schema(cls))
        cid = self._channel(f, key, sid, {WIRE_ENCODING: encoding_of(cls), ROLE: "wire"})
        f.writer.add_message(cid, log_time=log_time_ns, data=to_json(msg), publish_time=msg.t_ns, sequence=sequence)
        view = image_view(msg)
        if view is not None:
            vsid = self._schema(f, COMPRESSED_IMAGE, json.dumps(COMPRESSED_IMAGE_SCHEMA).encode())
            vcid = self._channel(f, key + VIEW_SUFFIX, vsid, {ROLE: "view"})
            f.writer.add_message(vcid, log_time=log_time_ns, data=view, publish_time=msg.t_ns, sequence=sequence)
        f.messages += 1
        self.total_messages += 1

    def add_metadata(self, name: str, data: dict[str, str], *, keep: bool = False) -> None:
        """A metadata record in the current file; with `keep`, also in every file opened after it (the latest
        `data` under each name)."""
        if keep:
            self._sticky[name] = dict(data)
        if self._file is not None:
            self._file.writer.add_metadata(name, data)

    def _rotate_if_needed(self, t_ns: int) -> _File:
        f = self._file
        if f is not None and (f.stream.tell() >= self.max_bytes or t_ns - f.opened_ns >= self.max_duration_ns):
            self._close_file()
            f = None
        if f is None:
            f = self._file = self._open(t_ns)
        return f

    def flush(self) -> None:
        """Closes the chunk in progress and pushes it to the OS: a kill after this loses nothing written."""
        if self._file is not None:
            self._file.writer.flush()

    def _close_file(self) -> None:
        if self._file is not None:
            self._file.writer.finish()
            self._file.stream.close()
            self._file = None

    def close(self) -> None:
        self._close_file()
