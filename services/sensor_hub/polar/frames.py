"""PMD data frames: header, sample content and the SDK's unit conversions for the Verity Sense streams."""

from __future__ import annotations

import math
import numbers
import struct
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from services.sensor_hub.polar.delta import decode_delta_samples, decode_raw_samples
from services.sensor_hub.polar.protocol import (
    DELTA_FRAME_BIT,
    FRAME_HEADER_LEN,
    FRAME_TYPE_MASK,
    MEASUREMENT_TYPE_MASK,
    MeasurementType,
    PmdDecodeError,
    measurement_name,
)
from services.sensor_hub.polar.timestamps import sample_timestamps

_HEADER = struct.Struct("<BQB")
_INT64_MAX = 2**63 - 1
_ONE = np.float32(1.0)
_MAX_FACTOR = 1000.0  # PMD factors are LSB scales (0.000244 G, …); larger values are corrupt responses


@dataclass(frozen=True)
class FrameHeader:
    """The first 10 bytes of a PMD data frame."""

    measurement_type: int
    frame_type: int
    compressed: bool
    timestamp_ns: int  # time of the last sample, ns since 2000-01-01T00:00:00Z


@dataclass(frozen=True, eq=False)
class PmdFrame:
    """A decoded PMD data frame: one timestamp (device epoch, ns) and one row of samples per sample."""

    measurement_type: int
    frame_type: int
    compressed: bool
    timestamp_ns: int
    timestamps_ns: np.ndarray
    samples: np.ndarray


Converter = Callable[[np.ndarray, np.float32], np.ndarray]


@dataclass(frozen=True)
class _Layout:
    channels: int
    value_bits: int  # reference-sample bits for delta frames, bits per value for raw frames
    convert: Converter


def parse_frame_header(data: bytes) -> FrameHeader:
    """Reads the header: type = byte0 & 0x3F, uint64 LE timestamp, frame type (bit 7 = delta-compressed)."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise PmdDecodeError(f"PMD frame must be bytes, got {type(data).__name__}")
    if len(data) < FRAME_HEADER_LEN:
        raise PmdDecodeError(f"PMD frame too short: {len(data)} bytes, need >= {FRAME_HEADER_LEN}")
    type_byte, timestamp_ns, frame_byte = _HEADER.unpack_from(data)
    if timestamp_ns > _INT64_MAX:
        raise PmdDecodeError(f"PMD frame timestamp {timestamp_ns} ns does not fit int64")
    return FrameHeader(
        measurement_type=type_byte & MEASUREMENT_TYPE_MASK,
        frame_type=frame_byte & FRAME_TYPE_MASK,
        compressed=bool(frame_byte & DELTA_FRAME_BIT),
        timestamp_ns=timestamp_ns,
    )


def decode_data_frame(
    data: bytes, *, factor: float = 1.0, previous_timestamp_ns: int = 0, sample_rate_hz: float | None = None
) -> PmdFrame:
    """Decodes one PMD data notification into SDK units (PPG counts, ACC mG, GYRO deg/s, MAG Gauss).

    `factor` is the one from the start response (1.0 when absent), `previous_timestamp_ns` the previous
    frame's time for the same (measurement, frame type) or 0 after a start, when `sample_rate_hz` is needed.
    Raises PmdDecodeError, naming the problem, for any malformed frame.
    """
    header = parse_frame_header(data)
    f32_factor = _checked_factor(factor)
    layout = _layout_for(header)
    content = bytes(data[FRAME_HEADER_LEN:])
    if header.compressed:
        raw = decode_delta_samples(content, layout.channels, layout.value_bits)
    else:
        raw = decode_raw_samples(content, layout.channels, layout.value_bits)
    timestamps = sample_timestamps(header.timestamp_ns, raw.shape[0], previous_timestamp_ns, sample_rate_hz)
    return PmdFrame(
        measurement_type=header.measurement_type,
        frame_type=header.frame_type,
        compressed=header.compressed,
        timestamp_ns=header.timestamp_ns,
        timestamps_ns=timestamps,
        samples=layout.convert(raw, f32_factor),
    )


def _checked_factor(factor: float) -> np.float32:
    if factor == 1.0 and type(factor) is float:  # the common case, kept off the slower checks below
        return _ONE
    if not (isinstance(factor, numbers.Real) and math.isfinite(factor) and 0 < factor <= _MAX_FACTOR):
        raise PmdDecodeError(f"PMD factor must be a finite number in (0, {_MAX_FACTOR:g}], got {factor!r}")
    return np.float32(factor)  # the SDK keeps the factor as a float32


def _layout_for(header: FrameHeader) -> _Layout:
    layout = _LAYOUTS.get((header.measurement_type, header.compressed, header.frame_type))
    if layout is None:
        kind = "delta" if header.compressed else "raw"
        raise PmdDecodeError(
            f"unsupported PMD frame: {measurement_name(header.measurement_type)} {kind} frame type {header.frame_type}"
        )
    return layout


def _raw_counts(raw: np.ndarray, factor: np.float32) -> np.ndarray:
    return raw


def _scaled_int(raw: np.ndarray, factor: np.float32) -> np.ndarray:
    """int(raw·factor) in float32, as the SDK does; a factor of exactly 1 leaves the values untouched."""
    return raw if factor == 1 else _float32_to_int(raw.astype(np.float32) * factor)


def _milli_g_from_g(raw: np.ndarray, factor: np.float32) -> np.ndarray:
    """ACC delta type 0 arrives in G: mG = int(raw·(factor·1000)), float32 throughout."""
    return _float32_to_int(raw.astype(np.float32) * (factor * np.float32(1000)))


def _scaled_float(raw: np.ndarray, factor: np.float32) -> np.ndarray:
    values = raw.astype(np.float32)
    return (values if factor == 1 else values * factor).astype(np.float64)


def _gauss_from_milligauss(raw: np.ndarray, factor: np.float32) -> np.ndarray:
    """MAG delta type 1: x, y, z in mG → Gauss; the 4th channel (calibration status 0–3) is kept as is."""
    out = np.empty(raw.shape, dtype=np.float64)
    out[:, :3] = _scaled_float(raw[:, :3], factor).astype(np.float32) / np.float32(1000)
    out[:, 3] = raw[:, 3]
    return out


def _float32_to_int(values: np.ndarray) -> np.ndarray:
    # Kotlin's Float.toInt(): truncate toward zero, saturate at the Int range.
    truncated = np.trunc(values).astype(np.float64)
    return np.clip(truncated, -(2.0**31), 2.0**31 - 1).astype(np.int64)


_PPG, _ACC, _GYRO, _MAG = MeasurementType.PPG, MeasurementType.ACC, MeasurementType.GYRO, MeasurementType.MAG

# (measurement type, delta-compressed, frame type) → layout; the Verity frame types of REFERENCE.md §Polar.
_LAYOUTS: dict[tuple[int, bool, int], _Layout] = {
    (_PPG, True, 0): _Layout(4, 24, _scaled_int),
    (_PPG, False, 0): _Layout(4, 24, _raw_counts),
    (_ACC, True, 0): _Layout(3, 16, _milli_g_from_g),
    (_ACC, True, 1): _Layout(3, 16, _scaled_int),
    (_ACC, False, 0): _Layout(3, 8, _raw_counts),
    (_ACC, False, 1): _Layout(3, 16, _raw_counts),
    (_ACC, False, 2): _Layout(3, 24, _raw_counts),
    (_GYRO, True, 0): _Layout(3, 16, _scaled_float),
    (_MAG, True, 0): _Layout(3, 16, _scaled_float),
    (_MAG, True, 1): _Layout(4, 16, _gauss_from_milligauss),
}
