"""HLK-LD6002 60 GHz radar UART protocol (TinyFrame): a streaming parser that resynchronizes after garbage.

Frame (REFERENCE.md §HLK-LD6002): SOF 0x01 · ID (2 B BE) · LEN (2 B BE) · TYPE (2 B BE) · header checksum
~XOR(SOF..TYPE) · DATA (LEN bytes, fields little-endian) · data checksum ~XOR(DATA), absent when LEN = 0.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Literal

SOF = 0x01
HEADER_LEN = 8  # SOF, ID, LEN, TYPE, header checksum

TYPE_PHASES = 0x0A13
TYPE_BREATH_RATE = 0x0A14
TYPE_HEART_RATE = 0x0A15
TYPE_DISTANCE = 0x0A16
TYPE_PRESENCE = 0x0F09

# The vendor tables print LEN 4 for every type (a copy error); these are the real data lengths.
DATA_LENGTHS = {TYPE_PHASES: 12, TYPE_BREATH_RATE: 4, TYPE_HEART_RATE: 4, TYPE_DISTANCE: 8}
# Presence is one byte in one open-source driver and a uint16 in another: accept 1–4 bytes, unsigned LE.
PRESENCE_LENGTHS = range(1, 5)
# Other types (firmware reports, acknowledgements) are skipped; a longer LEN is a corrupt header, not a frame.
MAX_OTHER_DATA_LEN = 64
DISTANCE_VALID = 1  # flag 1 = valid (the vendor document; one integration has it inverted)

Kind = Literal["phases", "breath_rate", "heart_rate", "distance", "presence"]


@dataclass(frozen=True)
class RadarReading:
    """One radar report: phases (total, breath, heart), rates in bpm, distance in cm, presence 0/1."""

    kind: Kind
    value: float | tuple[float, float, float] | None

    @property
    def has_reading(self) -> bool:
        """False for a rate of 0 ('no reading') and for a distance flagged invalid."""
        if self.kind in ("breath_rate", "heart_rate"):
            return self.value != 0.0
        return self.value is not None


@dataclass
class ParserCounters:
    frames: int = 0
    discarded_bytes: int = 0
    header_checksum_failures: int = 0
    data_checksum_failures: int = 0
    length_errors: int = 0
    other_types: int = 0
    nonfinite_values: int = 0  # a NaN or infinite float in a frame whose checksums pass: no reading

    @property
    def checksum_failures(self) -> int:
        return self.header_checksum_failures + self.data_checksum_failures


def checksum(data: bytes) -> int:
    """~(XOR of the bytes) & 0xFF."""
    value = 0
    for byte in data:
        value ^= byte
    return ~value & 0xFF


class Ld6002Parser:
    """Feed it whatever the UART delivers; it returns the readings of every complete, valid frame.

    Frames may be split across reads or arrive several per read. After garbage or a failed checksum the
    parser drops one byte and searches for the next SOF, so it recovers on the next good frame; the buffer
    never holds more than one frame's worth of bytes.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.counters = ParserCounters()

    @property
    def discarded_bytes(self) -> int:
        return self.counters.discarded_bytes

    @property
    def checksum_failures(self) -> int:
        return self.counters.checksum_failures

    @property
    def buffered_bytes(self) -> int:
        """Bytes held for an incomplete frame (bounded by the longest frame the parser waits for)."""
        return len(self._buffer)

    def reset(self) -> None:
        """Drops a partial frame (after the port was reopened)."""
        self.counters.discarded_bytes += len(self._buffer)
        self._buffer.clear()

    def feed(self, data: bytes) -> list[RadarReading]:
        buffer = self._buffer
        buffer += data
        readings: list[RadarReading] = []
        pos = 0
        while True:
            start = buffer.find(SOF, pos)
            if start < 0:
                self.counters.discarded_bytes += len(buffer) - pos
                pos = len(buffer)
                break
            self.counters.discarded_bytes += start - pos
            pos = start
            step = self._frame_at(buffer, pos, readings)
            if step == 0:
                break  # incomplete frame: wait for more bytes
            pos += step
        del buffer[:pos]
        return readings

    def _frame_at(self, buffer: bytearray, pos: int, readings: list[RadarReading]) -> int:
        """Bytes consumed at `pos` (a SOF): the whole frame, 1 to skip a false SOF, or 0 to wait for more."""
        if len(buffer) - pos < HEADER_LEN:
            return 0
        header = bytes(buffer[pos : pos + HEADER_LEN])
        if checksum(header[:7]) != header[7]:
            return self._reject("header_checksum_failures")
        length, frame_type = struct.unpack_from(">HH", header, 3)
        if not _length_allowed(frame_type, length):
            return self._reject("length_errors")
        total = HEADER_LEN + length + (1 if length else 0)
        if len(buffer) - pos < total:
            return 0
        data = bytes(buffer[pos + HEADER_LEN : pos + HEADER_LEN + length])
        if length and checksum(data) != buffer[pos + total - 1]:
            return self._reject("data_checksum_failures")
        self.counters.frames += 1
        reading = _decode(frame_type, data)
        if reading is None:
            self.counters.other_types += 1
            return total
        if not _finite(reading.value):
            # the XOR checksums miss an even number of flips of one bit: a NaN or inf is no measurement
            self.counters.nonfinite_values += 1
            reading = _NO_READING.get(reading.kind)
        if reading is not None:
            readings.append(reading)
        return total

    def _reject(self, counter: str) -> int:
        setattr(self.counters, counter, getattr(self.counters, counter) + 1)
        self.counters.discarded_bytes += 1
        return 1


def _length_allowed(frame_type: int, length: int) -> bool:
    if frame_type in DATA_LENGTHS:
        return length == DATA_LENGTHS[frame_type]
    if frame_type == TYPE_PRESENCE:
        return length in PRESENCE_LENGTHS
    return length <= MAX_OTHER_DATA_LEN


# what a non-finite value reports instead: a rate of 0 and an invalid distance are the device's "no reading";
# phases have no such value and are dropped
_NO_READING = {
    "breath_rate": RadarReading("breath_rate", 0.0),
    "heart_rate": RadarReading("heart_rate", 0.0),
    "distance": RadarReading("distance", None),
}


def _finite(value: float | tuple[float, float, float] | None) -> bool:
    if value is None:
        return True
    return all(math.isfinite(v) for v in value) if isinstance(value, tuple) else math.isfinite(value)


def _decode(frame_type: int, data: bytes) -> RadarReading | None:
    if frame_type == TYPE_PHASES:
        total, breath, heart = struct.unpack("<3f", data)
        return RadarReading("phases", (total, breath, heart))
    if frame_type == TYPE_BREATH_RATE:
        return RadarReading("breath_rate", struct.unpack("<f", data)[0])
    if frame_type == TYPE_HEART_RATE:
        return RadarReading("heart_rate", struct.unpack("<f", data)[0])
    if frame_type == TYPE_DISTANCE:
        flag, range_cm = struct.unpack("<If", data)
        return RadarReading("distance", range_cm if flag == DISTANCE_VALID else None)
    if frame_type == TYPE_PRESENCE:
        return RadarReading("presence", 1.0 if int.from_bytes(data, "little") else 0.0)
    return None


def encode_frame(frame_type: int, data: bytes, *, frame_id: int = 0) -> bytes:
    """A complete frame with both checksums (the simulator's and the tests' radar bytes)."""
    if not 0 <= frame_id <= 0xFFFF or not 0 <= frame_type <= 0xFFFF or len(data) > 0xFFFF:
        raise ValueError("LD6002 frame id, type and length are 16-bit fields")
    header = struct.pack(">BHHH", SOF, frame_id, len(data), frame_type)
    frame = header + bytes((checksum(header),)) + data
    return frame + bytes((checksum(data),)) if data else frame


def encode_reading(reading: RadarReading, *, frame_id: int = 0) -> bytes:
    """The frame the LD6002 sends for `reading` (an invalid distance is sent with flag 0 and range 0)."""
    value = reading.value
    if reading.kind == "phases":
        if not (isinstance(value, tuple) and len(value) == 3):
            raise ValueError(f"LD6002 phases need a (total, breath, heart) tuple, got {value!r}")
        return encode_frame(TYPE_PHASES, struct.pack("<3f", *value), frame_id=frame_id)
    if reading.kind == "distance":
        flag = 0 if value is None else DISTANCE_VALID
        return encode_frame(TYPE_DISTANCE, struct.pack("<If", flag, value or 0.0), frame_id=frame_id)
    if reading.kind == "presence":
        return encode_frame(TYPE_PRESENCE, struct.pack("<H", 1 if value else 0), frame_id=frame_id)
    rate_types = {"breath_rate": TYPE_BREATH_RATE, "heart_rate": TYPE_HEART_RATE}
    if reading.kind not in rate_types:
        raise ValueError(f"unknown LD6002 reading kind {reading.kind!r}")
    if not isinstance(value, float | int) or not math.isfinite(value):
        raise ValueError(f"LD6002 {reading.kind} needs a finite number, got {value!r}")
    return encode_frame(rate_types[reading.kind], struct.pack("<f", value), frame_id=frame_id)
